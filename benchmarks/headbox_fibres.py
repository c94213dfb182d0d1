"""The paper's 198-fibre 1 mm rigid population in a solved headbox field, on one core.

Prints the wall and CPU time of the tracking and, from a second (profiled) run, its split
into sphere centres + interpolation of U and grad U, the compiled kernels (forces,
constraints, wall contact, update), turbulent dispersion and Python; with
``--compare-contact`` the same population with the former rejection at the wall, on the
same compiled path in the same run (the ratio of the tracking times is the cost of the
contact model: the fastest of ``--repeat`` alternated runs of each, since the noise of a
shared machine only ever adds time; the ratio of each pair is printed too).
Needs a solved case: runs/headbox/flow (``make flow``).

    python benchmarks/headbox_fibres.py [--runs runs] [--case cases/headbox.toml] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    from pipeline.config import load_case, with_overrides
    from pipeline.fibres_stage import run_population
    from pipeline.foam_io import load_flow

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--case", default="cases/headbox.toml")
    ap.add_argument("--length", type=float, default=1e-3)
    ap.add_argument("--stiffness", default="rigid")
    ap.add_argument(
        "--turbulent", action="store_true", help="with turbulent dispersion (RSM field)"
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--compare-contact", action="store_true", help="also time the former wall rejection"
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="with --compare-contact: pairs of runs (contact, rejection) alternated; the "
        "ratio of the fastest of each (the machine's noise only ever adds time)",
    )
    args = ap.parse_args()
    case = load_case(args.case)
    case_dir = Path(args.runs) / case.name / "flow" / "case"
    if not (case_dir / "case.foam").is_file():
        raise SystemExit(f"no solved flow in {case_dir}: run `make flow` first")
    t0 = time.perf_counter()
    flow = load_flow(
        case_dir,
        extra_fields=("R", "epsilon") if args.turbulent else (),
        near_wall=case.fibres.near_wall_velocity,
        viscosity=case.flow.viscosity,
    )
    t_load = time.perf_counter() - t0
    stiff = args.stiffness if args.stiffness == "rigid" else float(args.stiffness)
    # warm-up (numba compilation is cached on disk after the first run)
    if args.turbulent:
        case = with_overrides(case, "fibres", realisations=1)
    kw = {"progress": False, "turbulent": args.turbulent}
    run_population(case, flow, args.length, stiff, **kw)  # compile / load the cache

    def timed(**extra):
        c0 = time.process_time()
        out = run_population(case, flow, args.length, stiff, **kw, **extra)
        return (*out, time.process_time() - c0)

    rows, s, res, cpu = timed()
    _, sp, _, _ = timed(profile=True)  # the same run, the interpolation timed apart
    parts = ("flow_time_s", "step_time_s", "wall_check_time_s", "dispersion_time_s")
    out = {
        "cells": int(flow.grid.px.size),
        "fibres": s["n_fibres"],
        "segments": s["n_segments"],
        "steps": s["steps"],
        "dt_s": s["dt_s"],
        "flow_load_s": t_load,
        "wall_time_s": s["wall_time_s"],
        "cpu_time_s": cpu,
        # split, from the profiled run: sphere centres + interpolation of U, grad U;
        # forces, constraints, contact and update (the compiled kernels); the rest
        "interpolation_s": sp["flow_time_s"],
        "kernel_s": sp["step_time_s"],
        "dispersion_s": sp["dispersion_time_s"],
        "python_s": sp["wall_time_s"] - sum(sp[k] for k in parts),
        "profiled_wall_time_s": sp["wall_time_s"],
        "segment_steps_per_s": res.segment_steps / s["wall_time_s"],
        "n_tracked": s["n_tracked"],
        "n_wall_contact": s["n_wall_contact"],
        "n_stalled": s["n_stalled"],
        "min_wall_gap_over_d": s["min_wall_gap_over_d"],
    }
    print(
        f"{out['fibres']} fibres x {out['segments']} segments ({args.stiffness}), "
        f"{out['steps']} steps of {out['dt_s']:g} s in {case_dir}"
    )
    print(
        f"  wall time {out['wall_time_s']:.1f} s (CPU {cpu:.1f} s); profiled run "
        f"{out['profiled_wall_time_s']:.1f} s: interpolation {out['interpolation_s']:.1f} s, "
        f"kernels {out['kernel_s']:.1f} s, turbulent dispersion {out['dispersion_s']:.1f} s, "
        f"Python {out['python_s']:.1f} s"
    )
    print(f"  {out['segment_steps_per_s']:.3e} segment-steps/s; field load {t_load:.1f} s")
    if args.compare_contact:
        _, s0, res0, cpu0 = timed(wall_contact=False)
        pairs = [(s["wall_time_s"], s0["wall_time_s"])]
        for _ in range(args.repeat - 1):  # alternated, so that drifts of the machine hit both
            _, sc, _, _ = timed()
            _, sr, _, _ = timed(wall_contact=False)
            pairs.append((sc["wall_time_s"], sr["wall_time_s"]))
            if sc["wall_time_s"] < s["wall_time_s"]:
                s = {**s, "wall_time_s": sc["wall_time_s"]}
            if sr["wall_time_s"] < s0["wall_time_s"]:
                s0 = {**s0, "wall_time_s": sr["wall_time_s"]}
        out["pair_ratios"] = [c / r for c, r in pairs]
        out["wall_time_rejection_s"] = s0["wall_time_s"]
        out["cpu_time_rejection_s"] = cpu0
        out["steps_rejection"] = s0["steps"]
        # tracking time (the stage's post-processing excluded), and per sphere update: the
        # contact keeps the fibres the rejection stopped, sliding slowly along the walls
        out["contact_cost_ratio"] = s["wall_time_s"] / s0["wall_time_s"]
        per = (s["wall_time_s"] / res.segment_steps) / (s0["wall_time_s"] / res0.segment_steps)
        out["contact_cost_ratio_per_segment_step"] = per
        out["segment_steps_ratio"] = res.segment_steps / res0.segment_steps
        print(
            f"  former rejection: {s0['wall_time_s']:.1f} s, {s0['steps']} steps "
            f"({s0['n_wall_contact']} stopped at a wall); with contact {s['wall_time_s']:.1f} s: "
            f"ratio {out['contact_cost_ratio']:.2f}, {out['segment_steps_ratio']:.2f}x the "
            f"sphere updates, {per:.2f}x the cost per sphere update"
        )
        print(
            f"  fastest of {len(pairs)} alternated runs each; the ratios of the pairs: "
            + ", ".join(f"{r:.2f}" for r in out["pair_ratios"])
        )
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
