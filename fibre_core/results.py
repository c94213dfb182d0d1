"""What :func:`fibre_core.integrate.simulate` returns: the recorded snapshots of a run
(:class:`History`) and the run with its final state, timings and wall-contact summary
(:class:`Result`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .contact import ContactModel
from .fibres import ACTIVE, STALLED, FibreState


@dataclass
class History:
    """Recorded snapshots: ``times (nr,)`` s, ``positions (nr, nf, n_max, 3)`` m,
    ``centres (nr, nf, 3)`` m, ``end_to_end (nr, nf, 3)`` m, ``status (nr, nf)``
    (:meth:`arrays`).

    A fibre that had stopped by the last snapshot has not moved since (the step leaves
    stopped fibres alone), so a snapshot after the first stop holds only the rows of the
    fibres still moving, ``(ids, rows)``, and :meth:`arrays` fills in the others from the
    snapshot before: a sliding tail of a few fibres costs little to record."""

    times: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    centres: list = field(default_factory=list)
    end_to_end: list = field(default_factory=list)
    status: list = field(default_factory=list)

    def add(self, t: float, state: FibreState) -> None:
        self.times.append(t)
        moving = None if not self.status else np.flatnonzero(self.status[-1] == ACTIVE)
        for rows, now in (
            (self.positions, state.positions),
            (self.centres, state.centres),
            (self.end_to_end, state.end_to_end),
        ):
            if moving is None or moving.size == state.n_fibres:
                rows.append(now())
            else:
                rows.append((moving, now(moving)))
        self.status.append(state.status.copy())

    def arrays(self, lazy_positions: bool = False) -> dict:
        """The snapshots as arrays. ``lazy_positions``: ``positions`` as
        :class:`SnapshotRecords`, which rebuilds a record when it is indexed, instead of the
        whole ``(nr, nf, n_max, 3)`` array (1.8 GB for 1188 fibres of 80 spheres over 800
        records, where the outputs read 18 sections and 120 frames of it)."""
        out = {"times": np.asarray(self.times), "status": np.asarray(self.status)}
        for name in ("positions", "centres", "end_to_end"):
            snaps = getattr(self, name)
            if not snaps:
                out[name] = np.asarray(snaps)
                continue
            records = SnapshotRecords(snaps)
            if name == "positions" and lazy_positions:
                out[name] = records
                continue
            full = np.empty(records.shape)
            for k in range(len(records)):
                full[k] = records.view(k)
            out[name] = full
        return out


class SnapshotRecords:
    """Snapshots of :class:`History` (whole, or the rows of the fibres still moving) as a
    read-only array ``(nr, nf, ...)`` that rebuilds each record when indexed:
    ``records[i]`` (a copy) or ``records[i, fibres]`` (those rows); for the sphere
    positions ``(nr, nf, n_max, 3)`` m. One record is kept; going forward applies the
    snapshots in between, going back starts again from the last whole snapshot before the
    record, so ascending records cost one pass over the snapshots in all."""

    def __init__(self, snaps: list):
        self._snaps = snaps
        self._at = -1
        self._buf = None
        first = snaps[0]
        self.shape = (len(snaps), *first.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def view(self, i: int) -> np.ndarray:
        """Record ``i`` as the kept buffer itself (valid until the next call)."""
        return self._seek(i)

    def _seek(self, i: int) -> np.ndarray:
        n = len(self._snaps)
        if not -n <= i < n:
            raise IndexError(f"record {i} of {n}")
        i %= n
        if self._buf is None or i < self._at:
            j = i
            while isinstance(self._snaps[j], tuple):
                j -= 1  # the first snapshot is whole
            self._buf, self._at = np.array(self._snaps[j], dtype=float), j
        for k in range(self._at + 1, i + 1):
            snap = self._snaps[k]
            if isinstance(snap, tuple):
                self._buf[snap[0]] = snap[1]
            else:
                self._buf[...] = snap
        self._at = i
        return self._buf

    def __getitem__(self, key):
        if isinstance(key, tuple):
            i, fibres = key
            return self._seek(int(i))[fibres].copy()
        return self._seek(int(key)).copy()


@dataclass
class Result:
    state: FibreState
    history: History
    time: float
    steps: int
    max_joint_gap: float  # m, largest over the run, of the state after each step
    max_joint_defect: float  # m, largest joint drift within one step, before correction
    wall_time_s: float
    flow_time_s: float  # s, flow evaluation (interpolation) at the sphere centres
    step_time_s: float  # s, the compiled fibre kernels
    wall_check_time_s: float  # s, the wall-contact test
    # s, the dispersion model's Python part: its random numbers, and its refreshes of R and
    # epsilon where they run in Python (a mesh field refreshes them inside the compiled
    # step: counted in step_time_s)
    dispersion_time_s: float = 0.0
    segment_steps: int = 0  # sphere updates done (sum over steps of active spheres)
    contact: ContactModel | None = None
    stalled_at_time_limit: int = 0  # fibres still short of x_end at t_end (with stall_time)

    def summary(self) -> dict:
        d = self.state.props.diameter
        st = self.state
        gap = float(st.wall_gap_min.min()) if st.n_fibres else math.inf
        wall = {
            "wall_contact_model": self.contact is not None,
            "n_stalled": int((st.status == STALLED).sum()),
            "n_stalled_at_time_limit": self.stalled_at_time_limit,
            "fibres_touching_wall": int((st.wall_touches > 0).sum()),
            "wall_touches": int(st.wall_touches.sum()),
            # fibre-steps whose contact solve was still changing after its last allowed
            # solve (contact.MAX_CONTACT_ITERATIONS): in the active set, and (the set
            # settled) only in a sphere's friction coefficient; the fibres they were in
            "contact_unsettled_steps": int(st.contact_unsettled.sum()),
            "fibres_contact_unsettled": int((st.contact_unsettled > 0).sum()),
            "friction_unsettled_steps": int(st.friction_unsettled.sum()),
            # fibre-steps pressed on a wall (each adds dt to the fibre's wall_time)
            "contact_steps": int(round(float(st.wall_time.sum()) * self.steps / self.time))
            if self.time > 0
            else 0,
            "min_wall_gap_m": gap if math.isfinite(gap) else None,
            "min_wall_gap_over_d": gap / d if math.isfinite(gap) else None,
        }
        if self.contact is not None:
            wall.update(
                wall_friction=self.contact.friction,
                contact_stiffness_n_per_m=self.contact.stiffness,
                contact_tolerance_over_d=self.contact.tolerance,
            )
        return {
            **wall,
            "time_s": self.time,
            "steps": self.steps,
            "max_joint_gap_m": self.max_joint_gap,
            "max_joint_gap_over_d": self.max_joint_gap / d,
            "max_joint_defect_over_d": self.max_joint_defect / d,
            "wall_time_s": self.wall_time_s,
            "flow_time_s": self.flow_time_s,
            "step_time_s": self.step_time_s,
            "wall_check_time_s": self.wall_check_time_s,
            "dispersion_time_s": self.dispersion_time_s,
        }
