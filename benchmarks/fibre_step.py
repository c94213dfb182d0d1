"""Fibre time-step throughput: segment-steps per second on one core.

198 rigid fibres x 40 segments (1 mm at d = 25 um) in simple shear, plus the
scaling of the cost with n_segments (10, 40, 160) and n_fibres, and the
flexible kernel for comparison. Run with OMP_NUM_THREADS=1.

    python benchmarks/fibre_step.py [--json] [--steps N]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from fibre_core import FibreProperties, release, simple_shear, simulate  # noqa: E402


def rate(n_fibres: int, n_seg: int, steps: int, stiffness="rigid") -> dict:
    props = FibreProperties()
    rng = np.random.default_rng(0)
    centres = np.zeros((n_fibres, 3))
    centres[:, 1] = rng.uniform(-1e-3, 1e-3, n_fibres)
    angles = rng.uniform(0, np.pi, n_fibres)
    flow = simple_shear(100.0)
    dt = 1e-5
    warm = release(props, centres[:2], angles[:2], n_seg * props.diameter, stiffness)
    simulate(warm, flow, dt=dt, t_end=3 * dt)  # compile
    state = release(props, centres, angles, n_seg * props.diameter, stiffness)
    t0 = time.perf_counter()
    res = simulate(state, flow, dt=dt, t_end=steps * dt)
    wall = time.perf_counter() - t0
    seg_steps = n_fibres * n_seg * res.steps
    return {
        "n_fibres": n_fibres,
        "n_segments": n_seg,
        "mode": "rigid" if stiffness == "rigid" else "flexible",
        "steps": res.steps,
        "wall_s": wall,
        "segment_steps_per_s": seg_steps / wall,
        "us_per_step": 1e6 * wall / res.steps,
        "flow_share": res.flow_time_s / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the headline figure as JSON last")
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    rows = [rate(198, 40, args.steps)]
    for n_seg in (10, 40, 160):
        rows.append(rate(198, n_seg, args.steps))
    for nf in (50, 198, 800):
        rows.append(rate(nf, 40, args.steps))
    rows.append(rate(198, 40, max(args.steps // 4, 100), stiffness=2.6e-14))
    print(f"{'mode':>9} {'fibres':>7} {'segs':>5} {'us/step':>9} {'seg-steps/s':>12} {'flow %':>7}")
    for r in rows:
        print(
            f"{r['mode']:>9} {r['n_fibres']:>7} {r['n_segments']:>5} {r['us_per_step']:>9.1f} "
            f"{r['segment_steps_per_s']:>12.3e} {100 * r['flow_share']:>6.1f}%"
        )
    head = rows[0]["segment_steps_per_s"]
    if args.json:
        print(json.dumps({"segment_steps_per_s": head, "rows": rows[1:]}))
    else:
        print(f"headline (198 rigid x 40, shear): {head:.3e} segment-steps/s")


if __name__ == "__main__":
    main()
