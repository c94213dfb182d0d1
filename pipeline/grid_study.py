"""Grid-independence study over the paper's grid series (20k ... 105k cells)."""

from __future__ import annotations

import json
from pathlib import Path

from .config import Case, with_overrides
from .runfolder import RunFolder, write_rows
from .stages import run_flow

LEVELS = ("20k", "40k", "60k", "85k", "105k")


def grid_study(case: Case, runs: Path, progress: bool = True, levels=LEVELS) -> Path:
    """Solve the flow on each grid; tabulate outlet U_max, peak dU/dx and wall time."""
    rows = []
    for level in levels:
        c = with_overrides(case, "mesh", level=level)
        c = Case(
            name=f"{case.name}-{level}",
            geometry=c.geometry,
            mesh=c.mesh,
            flow=c.flow,
            fibres=c.fibres,
            source=c.source,
        )
        rf = RunFolder(c, runs)
        flow_dir = run_flow(c, rf, progress=progress)
        s = json.loads((flow_dir / "summary.json").read_text())
        rows.append(
            {
                "level": level,
                "cells": s["cells"],
                "outlet_umax": s["outlet_umax"],
                "peak_dudx": s["peak_dudx"],
                "re_outlet_half_height": s["re_outlet_half_height"],
                "iterations": s["iterations"],
                "wall_time_s": s["wall_time_s"],
            }
        )
    ref = rows[-1]["outlet_umax"]
    for r in rows:
        r["umax_change_vs_finest"] = r["outlet_umax"] / ref - 1.0
    out = runs / f"{case.name}-grid-study"
    out.mkdir(parents=True, exist_ok=True)
    write_rows(out / "grid_study.csv", rows)
    (out / "grid_study.json").write_text(json.dumps(rows, indent=2) + "\n")
    for r in rows:
        print(
            f"{r['level']:>5} {r['cells']:>7} cells  U_max {r['outlet_umax']:.4f} m/s "
            f"({100 * r['umax_change_vs_finest']:+.2f}%)  peak dU/dx {r['peak_dudx']:.1f} 1/s "
            f" {r['wall_time_s']:.0f} s"
        )
    return out
