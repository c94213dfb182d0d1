"""CFD field interpolation speed: the structured dual-grid interpolator vs VTK's probe.

Uses a solved case (default: runs/smoke/flow/case, made by `make smoke`; or --case-dir).
Prints points per second of both on the same random interior points, the speed-up and
the difference from the probe relative to the local |U|.

    python benchmarks/interpolation.py [--case-dir DIR] [--points N] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main() -> None:
    import pyvista as pv

    from pipeline.foam_io import load_flow

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case-dir", default="runs/smoke/flow/case")
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    case_dir = Path(args.case_dir)
    if not (case_dir / "case.foam").is_file():
        raise SystemExit(f"no solved case in {case_dir}: run `make smoke` first")
    t0 = time.perf_counter()
    flow = load_flow(case_dir)
    t_load = time.perf_counter() - t0
    g = flow.grid
    rng = np.random.default_rng(0)
    n = args.points
    x = rng.uniform(g.x_nodes[0], g.x_nodes[-1], n)
    y = rng.uniform(-0.49, 0.49, n) * g.height(x)
    pts = np.stack([x, y, np.full(n, 5e-4)], axis=1)
    flow.evaluate(pts[:10])  # compile
    t0 = time.perf_counter()
    reps = 5
    for _ in range(reps):
        u, grad = flow.evaluate(pts)
    t_ours = (time.perf_counter() - t0) / reps
    reader = pv.OpenFOAMReader(str(case_dir / "case.foam"))
    reader.set_active_time_value(reader.time_values[-1])
    mesh = reader.read()["internalMesh"]
    cloud = pv.PolyData(pts)
    t0 = time.perf_counter()
    probe = cloud.sample(mesh)
    t_probe = time.perf_counter() - t0
    up = np.asarray(probe.point_data["U"])
    interior = np.abs(y) < 0.4 * g.height(x)
    rel = np.linalg.norm(u - up, axis=1) / np.maximum(np.linalg.norm(up, axis=1), 1e-12)
    out = {
        "cells": int(mesh.n_cells),
        "points": n,
        "load_s": t_load,
        "interp_points_per_s": n / t_ours,
        "probe_points_per_s": n / t_probe,
        "speedup": t_probe / t_ours,
        "interior_rel_diff_median": float(np.median(rel[interior])),
        "interior_rel_diff_p99": float(np.quantile(rel[interior], 0.99)),
    }
    print(f"case {case_dir} ({out['cells']} cells), {n} random points, one core")
    print(f"  dual-grid interpolator (U and grad U): {out['interp_points_per_s']:.3e} points/s")
    print(f"  VTK probe (pyvista sample, U only):    {out['probe_points_per_s']:.3e} points/s")
    print(
        f"  speed-up {out['speedup']:.1f}x; interior |dU|/|U| median "
        f"{out['interior_rel_diff_median']:.2e}, 99th percentile {out['interior_rel_diff_p99']:.2e}"
    )
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
