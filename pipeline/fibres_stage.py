"""The fibre stage: the paper's release experiment in a flow, per population.

Fibres are released at rest at ``x* = release_x_star`` from ``spanwise_positions``
positions ``y0* = y0 / (h(x0)/2)`` between the axis (0) and ``1 - wall_margin``
(default: the wall), times ``orientations`` angles ``alpha0 = -90 + 180 k / n`` deg;
a fibre that would not fit at its angle there is moved towards the axis until all
its spheres clear the walls (``y0_star`` is where it was released). Fibres are
tracked, with sphere-wall contact (:mod:`fibre_core.contact`), until their centre
reaches ``x* = x_end_star`` (``tracked``); one without progress in x over
``fibres.stall_time`` ends ``stalled`` (counted). One population per (length, stiffness) in
the mean flow (the paper's experiment) and, for the stiffnesses listed in
``fibres.turbulent_dispersion``, one more with turbulent dispersion from the RSM field
(:mod:`fibre_core.turbulence`), with ``fibres.realisations`` independent copies of the
release grid (seeded from ``fibres.seed``). Populations released in 3D
(``fibres.release_orientation``, ``fibres.isotropic_3d``): :mod:`pipeline.fibres_3d`.
"""

from __future__ import annotations

import csv
import json
import multiprocessing
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from fibre_core import FibreProperties, release, simulate
from fibre_core.contact import ContactModel
from fibre_core.dispersion import Dispersion
from fibre_core.fibres import ACTIVE, REACHED, STATUS_NAMES, WALL_CONTACT
from fibre_core.integrate import joint_angles
from fibre_core.orientation import (
    bootstrap_intervals,
    fit_gaussian,
    fopd,
    histogram_anisotropy,
    in_plane_angle,
    order_parameter,
)
from fibre_core.turbulence import DispersionModel
from geometry.contraction import Contraction

from . import fibres_3d
from .config import Case, ConfigError
from .populations import (
    population_jobs,
    population_name,
    population_seed,
    population_weight,
    release_centres,
    release_layout,
    wall_effect,
)
from .runfolder import write_rows
from .sensitivity import FOPD_BINS, outlet_statistics

#: Fluid density of water (kg/m^3): mu = rho nu for the drag law.
WATER_DENSITY = 998.2
#: How many times the bulk transit time a population may take before it is declared stuck.
TIME_FACTOR = 8.0
MAX_VTK_FRAMES = 120


def run_population(
    case: Case,
    flow,
    length: float,
    stiffness,
    progress: bool = True,
    slot: int = 0,
    turbulent: bool = False,
    wall_contact: bool | None = None,
    three_d: bool = False,
    profile: bool = False,
):
    """Release and track one population; returns (table rows, summary, result).

    ``profile``: time the flow interpolation apart (benchmarks; see ``simulate``).

    ``three_d``: an ``isotropic_3d`` release (also when ``fibres.release_orientation``
    says so) instead of the planar grid of angles. ``wall_contact=False``: the former
    rejection (a fibre stops at its first wall touch), for comparisons and benchmarks;
    ``None``: as ``fibres.wall_contact`` says for this stiffness.
    """
    three_d = three_d or case.fibres.release_orientation == "isotropic_3d"
    if wall_contact is None:  # fibres.wall_contact: "all", or "rigid" fibres only
        wall_contact = case.fibres.wall_contact == "all" or stiffness == "rigid"
    geom = Contraction.from_case(case.geometry)
    f = case.fibres
    props = FibreProperties(f.diameter, f.density, case.flow.viscosity, WATER_DENSITY)
    x0 = f.release_x_star * geom.length
    half = 0.5 * float(geom.height(x0))
    y0s, a0s = release_layout(case)
    dirs = fibres_3d.release_directions(f) if three_d else None
    n_dir = dirs.shape[0] if three_d else a0s.size
    Y, D = np.meshgrid(y0s, np.arange(n_dir), indexing="ij")
    copies = f.realisations if turbulent else 1
    Y, D = np.tile(Y.ravel(), copies), np.tile(D.ravel(), copies)
    realisation = np.repeat(np.arange(copies), y0s.size * n_dir)
    A = fibres_3d.in_plane_release_angle(dirs[D]) if three_d else a0s[D]
    centres = np.zeros((Y.size, 3))
    centres[:, 0] = x0
    centres[:, 1] = Y * half
    p0 = dirs[D] if three_d else np.radians(A)
    centres = release_centres(case, flow, centres, p0, length)
    y_release = centres[:, 1] / half
    state = release(props, centres, p0, length, stiffness)
    x_end = f.x_end_star * geom.length
    transit = (x_end - x0) / float(geom.mean_velocity(case.flow.flow_rate, x0))
    name = population_name(length, stiffness, turbulent, three_d)
    dispersion = None
    if turbulent:
        model = DispersionModel(
            seed=population_seed(case, length, stiffness, three_d),
            c_lagrangian=f.lagrangian_time_constant,
            c_rotation=f.rotation_time_constant,
            rotation_scale=f.rotation_scale,
            **fibres_3d.dispersion_options(three_d),
        )
        dispersion = Dispersion(model, np.full(Y.size, length), state.nseg, case.flow.viscosity)
    res = simulate(
        state,
        flow,
        dt=f.dt,
        t_end=TIME_FACTOR * transit,
        x_end=x_end,
        record_interval=f.record_interval,
        contact=ContactModel(f.wall_friction, f.contact_stiffness, f.contact_tolerance)
        if wall_contact
        else None,
        check_walls=not wall_contact,
        stall_time=f.stall_time,
        progress=progress,
        desc=f"fibres {name}",
        expected_steps=int(1.2 * transit / f.dt),
        position=slot,
        dispersion=dispersion,
        profile=profile,
    )
    st = res.state
    lost = np.flatnonzero(st.status == ACTIVE)
    if lost.size:
        raise RuntimeError(
            f"{name}: {lost.size} fibres neither reached x* = {f.x_end_star} nor stalled "
            f"within {TIME_FACTOR} transit times"
        )
    a_out = in_plane_angle(st.end_to_end())
    bends = np.degrees(joint_angles(st))
    cen = st.centres()
    rows = []
    for k in range(st.n_fibres):
        rows.append(
            {
                "fibre": k,
                "length": length,
                "stiffness": "rigid" if stiffness == "rigid" else float(stiffness),
                "turbulent": int(turbulent),
                "realisation": int(realisation[k]),
                "y0_star": float(y_release[k]),
                "alpha0_deg": float(A[k]),
                "status": STATUS_NAMES[int(st.status[k])],
                "alpha_out_deg": float(a_out[k]),
                "x_star_stop": float(cen[k, 0] / geom.length),
                "t_stop_s": float(st.t_stop[k]),
                "max_joint_angle_deg": float(bends[k]),
                "wall_touches": int(st.wall_touches[k]),
                "wall_time_s": float(st.wall_time[k]),
                "min_wall_gap_over_d": float(min(st.wall_gap_min[k], 1e9) / f.diameter),
            }
        )
    if three_d:
        for row, extra in zip(rows, fibres_3d.fibre_columns(dirs[D], st.end_to_end()), strict=True):
            row.update(extra)
    tracked = st.status == REACHED
    summary = {
        "population": name,
        "length_m": length,
        "stiffness": "rigid" if stiffness == "rigid" else float(stiffness),
        "turbulent_dispersion": bool(turbulent),
        "realisations": int(copies),
        "seed": dispersion.model.seed if dispersion else None,
        "n_fibres": int(st.n_fibres),
        "n_tracked": int(tracked.sum()),
        "n_wall_contact": int((st.status == WALL_CONTACT).sum()),
        "n_segments": int(st.nseg[0]),
        "dt_s": f.dt,
        "max_joint_angle_deg": float(bends.max()),
        **res.summary(),
    }
    if stiffness != "rigid":
        # bending over viscous forces at the ideal outlet strain rate U_out h'/h_out
        u_out = float(geom.mean_velocity(case.flow.flow_rate, geom.length))
        rate = u_out * (geom.inlet_height - geom.outlet_height) / (geom.length * geom.outlet_height)
        summary["dimensionless_stiffness_outlet"] = float(stiffness / (props.mu * rate * length**4))
    if tracked.sum() >= 2:
        c, pdf = fopd(a_out[tracked], FOPD_BINS)
        fit = fit_gaussian(c, pdf)
        summary.update(
            {
                "anisotropy": fit.anisotropy,
                "anisotropy_histogram": histogram_anisotropy(c, pdf),
                "fit": fit.as_dict(),
                "mean_abs_alpha_release_deg": float(np.abs(A[tracked]).mean()),
                "mean_abs_alpha_out_deg": float(np.abs(a_out[tracked]).mean()),
                # <cos 2 alpha>: 0 isotropic, 1 all along x; robust where Psi(90) is sparse
                "order_parameter_release": order_parameter(A[tracked]),
                "order_parameter_out": order_parameter(a_out[tracked]),
                "bootstrap_95": bootstrap_intervals(a_out[tracked], FOPD_BINS),
            }
        )
        summary["fopd"] = {"alpha_deg": c.tolist(), "pdf": pdf.tolist()}
        summary["wall_effect"] = wall_effect(a_out, tracked, st.wall_touches, y_release)
        # core (|y0*| < 0.5) vs near-wall releases (issue 10)
        summary["outlet_split"] = outlet_statistics(a_out[tracked], Y[tracked], FOPD_BINS)
    else:
        summary.update({"anisotropy": None, "fit": None})
    if three_d:
        summary["release_orientation"] = "isotropic_3d"
        summary["dispersion_3d"] = bool(fibres_3d.dispersion_options(three_d)) and turbulent
        summary["orientation_3d"], summary["orientation_along_x"] = fibres_3d.population_statistics(
            dirs[D], st, res.history.arrays(), x0, x_end, geom.length
        )
    return rows, summary, res


def _write_population(out: Path, rows, summary, res, case: Case) -> None:
    from .history_io import save_history
    from .vtk_out import write_trajectories

    out.mkdir(parents=True, exist_ok=True)
    write_rows(out / "fibres.csv", rows)
    fo = summary.pop("fopd", None)
    along = summary.pop("orientation_along_x", None)
    if along:
        write_rows(out / "orientation_along_x.csv", along)
    with open(out / "fopd.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["alpha_deg", "pdf"])
        if fo:
            for a, p in zip(fo["alpha_deg"], fo["pdf"], strict=True):
                w.writerow([f"{a:.6g}", f"{p:.8g}"])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    h = res.history.arrays()
    f, length = case.fibres, case.geometry.length
    save_history(out / "history.npz", h, length, f.release_x_star, f.x_end_star)
    write_trajectories(out / "vtk", h, res.state.nseg, case.geometry.length, MAX_VTK_FRAMES)


def _population_job(
    case: Case,
    flow_dir: Path,
    work: Path,
    length,
    stiffness,
    turbulent,
    three_d,
    progress,
    slot,
    run_id: str | None = None,
):
    """One population, loaded, run and written (also the body of a worker process).

    The files are written to a scratch folder and renamed into ``work`` only while
    ``work`` still belongs to this attempt of the stage (its ``.run_id`` is ``run_id``):
    a worker outliving a killed stage never writes into the next attempt's folder
    (``None``: the attempt that owns ``work`` now). The summary, tagged with ``run_id``,
    is written by this process, from its results.
    """
    from .foam_io import load_flow_cached
    from .runfolder import RUN_ID

    if run_id is None:
        run_id = (work / RUN_ID).read_text() if (work / RUN_ID).is_file() else ""

    t0 = time.perf_counter()
    flow = load_flow_cached(
        flow_dir / "case",
        extra_fields=("R", "epsilon") if turbulent else (),
        near_wall=case.fibres.near_wall_velocity,
        viscosity=case.flow.viscosity,
    )
    t_load = time.perf_counter() - t0
    rows, summary, res = run_population(
        case, flow, length, stiffness, progress, slot, turbulent=turbulent, three_d=three_d
    )
    summary["flow_load_s"] = t_load
    summary["run_id"] = run_id
    name = summary["population"]
    scratch = work / f".{name}.{os.getpid()}"
    _write_population(scratch, rows, summary, res, case)
    owner = (work / RUN_ID).read_text() if (work / RUN_ID).is_file() else ""
    if owner != run_id:
        shutil.rmtree(scratch, ignore_errors=True)
        raise RuntimeError(f"{name}: the stage folder {work} now belongs to another run")
    os.rename(scratch, work / name)  # fails if the population was written already
    return summary


def run_one_population(case: Case, flow_dir: Path, work: Path, job, progress: bool = False) -> dict:
    """One population ``job`` of :func:`population_jobs` into ``work/<population>/``.

    The same files as in the fibre stage; a sweep runs each population as its own task
    and completes the stage with :func:`finish_stage`. Returns its summary.
    """
    from .runfolder import RUN_ID

    run_id = (work / RUN_ID).read_text() if (work / RUN_ID).is_file() else ""
    length, stiffness, turbulent, three_d = job
    return _population_job(
        case, flow_dir, work, length, stiffness, turbulent, three_d, progress, 0, run_id
    )


def finish_stage(case: Case, flow_dir: Path, work: Path, summaries: dict) -> dict:
    """``populations.json`` (summaries by name, in the report's order) and the stage-wide
    outputs, once every population of ``work`` is written."""
    out = {name: summaries[name] for name in (population_name(*j) for j in population_jobs(case))}
    (work / "populations.json").write_text(json.dumps(out, indent=2) + "\n")
    if case.fibres.turbulent_dispersion:
        # D_r(x) and Pe(x) along the centreline and a near-wall line (pipeline/peclet.py)
        from .foam_io import load_flow
        from .peclet import write as write_peclet

        (work / "peclet").mkdir(exist_ok=True)
        write_peclet(case, load_flow(flow_dir / "case", ("R", "epsilon")), work / "peclet")
    if any(fibres_3d.is_3d_name(n) for n in out):
        from .figures_3d import population_figures

        population_figures(work, case)
    return out


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's processes now (a running population is not waited for)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        if proc.is_alive():
            proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)


def run_populations(case: Case, flow_dir: Path, work: Path, progress: bool = True) -> dict:
    """Every (length, stiffness) population of the case in the flow of ``flow_dir``.

    Populations are independent: with ``fibres.workers`` > 1 (0: one per core) they run in
    that many processes, each single-threaded; the longest are started first. Workers die
    with this process (:mod:`foam_cases.procs`), ignore Ctrl-C (this process stops them),
    and ``populations.json`` is assembled from the summaries they wrote, each checked to
    carry this attempt's run id.
    """
    from foam_cases.procs import worker_init

    from .runfolder import RUN_ID, StageError

    run_id = (work / RUN_ID).read_text() if (work / RUN_ID).is_file() else ""
    order = [population_name(*j) for j in population_jobs(case)]
    if len(set(order)) != len(order):
        raise ConfigError("fibres.lengths", f"populations listed twice: {order}")
    jobs = population_jobs(case)
    jobs.sort(key=lambda j: -population_weight(case, j))  # the costliest first
    workers = case.fibres.workers or (os.cpu_count() or 1)
    workers = max(1, min(workers, len(jobs)))
    if workers == 1:
        for length, stiffness, turb, three_d in jobs:
            _population_job(
                case, flow_dir, work, length, stiffness, turb, three_d, progress, 0, run_id
            )
    else:
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=worker_init, initargs=(os.getpid(),)
        )
        try:
            futures = [
                pool.submit(
                    _population_job,
                    case,
                    flow_dir,
                    work,
                    L,
                    k,
                    t,
                    d3,
                    progress,
                    i % workers,
                    run_id,
                )
                for i, (L, k, t, d3) in enumerate(jobs)
            ]
            for fut in futures:
                fut.result()
        except BaseException:
            _stop_workers(pool)
            raise
        pool.shutdown(wait=True)
    out = {}
    for name in order:
        path = work / name / "summary.json"
        try:
            s = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise StageError(f"fibres: {path} is missing or unreadable") from exc
        if s.get("run_id") != run_id or s.get("population") != name:
            raise StageError(f"fibres: {path} was not written by this run; not accepted")
        out[name] = s
    return finish_stage(case, flow_dir, work, out)
