"""A population simulated in parts: which fibres each part holds, and the population's
:class:`~fibre_core.results.Result` combined from the parts' results.

The fibres of a population do not interact, the time step is shared, and every event of
:func:`fibre_core.integrate.simulate` (snapshots, stall checks, refreshes of the turbulence
statistics) falls on a step number, not on the state of other fibres; the random numbers
of a turbulent population are drawn for all its fibres in one stream and each fibre takes
its own (:class:`fibre_core.dispersion.Dispersion` ``members``). So a fibre's path is the
same to the last bit whichever part it is simulated in, and the combined result equals the
result of the whole population (tested): the parts can run in different processes.
"""

from __future__ import annotations

import numpy as np

from .fibres import FibreState
from .results import History, Result

#: Per-fibre arrays of :class:`FibreState` (``(nf,)``), copied by fibre.
_PER_FIBRE = ("nseg", "ei", "status", "t_stop", "rigid", "wall_touches", "wall_time",
              "wall_gap_min", "contact_unsettled", "friction_unsettled")  # fmt: skip
_RIGID_ROWS = ("r_centre", "r_dir", "r_vel", "r_omega")
_FLEXIBLE_ROWS = ("f_pos", "f_dir", "f_vel", "f_omega")


def part_members(n_fibres: int, part: int, n_parts: int) -> np.ndarray:
    """Fibre indices of part ``part`` of ``n_parts``: every ``n_parts``-th fibre, so that each
    part holds fibres from every release position and angle (alike in cost)."""
    if not (n_parts >= 1 and 0 <= part < n_parts):
        raise ValueError(f"part must satisfy 0 <= part < n_parts, got {part} of {n_parts}")
    return np.arange(part, n_fibres, n_parts, dtype=np.int64)


def combine_states(states: list[FibreState], members: list[np.ndarray]) -> FibreState:
    """The population's state from parts: ``states[j]`` holds fibres ``members[j]``; every
    fibre ``0 .. n-1`` is in exactly one part."""
    ids = np.concatenate(members)
    n = ids.size
    if not np.array_equal(np.sort(ids), np.arange(n)):
        raise ValueError("the parts must hold each fibre of the population exactly once")
    width = {s.f_pos.shape[1] for s in states if s.flexible_ids.size}
    if len(width) > 1:
        raise ValueError("the parts' flexible blocks differ in width")
    first = states[0]
    cols = {}
    for name in _PER_FIBRE:
        ref = getattr(first, name)
        out = np.empty(n, dtype=ref.dtype)
        for s, m in zip(states, members, strict=True):
            out[m] = getattr(s, name)
        cols[name] = out
    rigid = cols["rigid"]
    index = np.zeros(n, dtype=np.int64)
    rid, fid = np.flatnonzero(rigid), np.flatnonzero(~rigid)
    index[rid], index[fid] = np.arange(rid.size), np.arange(fid.size)
    w = width.pop() if width else first.f_pos.shape[1]
    blocks = {}
    for names, count, own in ((_RIGID_ROWS, rid.size, "rigid_ids"),
                              (_FLEXIBLE_ROWS, fid.size, "flexible_ids")):  # fmt: skip
        for name in names:
            row = (3,) if name in _RIGID_ROWS else (w, 3)
            out = np.zeros((count, *row))
            for s, m in zip(states, members, strict=True):
                mine = getattr(s, own)  # the part's fibres of this block, in row order
                if mine.size:
                    out[index[m[mine]]] = getattr(s, name)
            blocks[name] = out
    return FibreState(props=first.props, index=index, **cols, **blocks)


def combine_histories(histories: list[History], members: list[np.ndarray]) -> History:
    """The population's snapshots from the parts'. A part ends when its last fibre stops,
    so it has fewer snapshots than the part that ran longest (whose snapshot times are the
    whole population's); a stopped fibre does not move, so at a later time it is where the
    part's last snapshot at or before that time has it."""
    times = max((np.asarray(h.times) for h in histories), key=len)
    n = int(sum(m.size for m in members))
    out = History()
    out.times = [float(t) for t in times]
    full = {}
    for h, m in zip(histories, members, strict=True):  # one part's arrays at a time
        a = h.arrays()
        at = np.searchsorted(a["times"], times, side="right") - 1
        for name in ("positions", "centres", "end_to_end", "status"):
            if name not in full:
                full[name] = np.empty((times.size, n, *a[name].shape[2:]), a[name].dtype)
            full[name][:, m] = a[name][at]
        del a
    for name, values in full.items():
        setattr(out, name, list(values))  # views of one array per quantity
    return out


def combine_results(results: list[Result], members: list[np.ndarray]) -> Result:
    """The population's result from the parts' (``results[j]`` of fibres ``members[j]``):
    states and snapshots combined; run time and steps the longest part's, joint gaps and
    defects the largest, timings and segment-steps summed (CPU time of all parts)."""
    return Result(
        state=combine_states([r.state for r in results], members),
        history=combine_histories([r.history for r in results], members),
        time=max(r.time for r in results),
        steps=max(r.steps for r in results),
        max_joint_gap=max(r.max_joint_gap for r in results),
        max_joint_defect=max(r.max_joint_defect for r in results),
        wall_time_s=sum(r.wall_time_s for r in results),
        flow_time_s=sum(r.flow_time_s for r in results),
        step_time_s=sum(r.step_time_s for r in results),
        wall_check_time_s=sum(r.wall_check_time_s for r in results),
        dispersion_time_s=sum(r.dispersion_time_s for r in results),
        segment_steps=sum(r.segment_steps for r in results),
        contact=results[0].contact,
        stalled_at_time_limit=sum(r.stalled_at_time_limit for r in results),
    )
