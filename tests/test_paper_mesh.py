"""The paper's mesh (85k cells) through real OpenFOAM with LRR: the outlet Reynolds number."""

import json
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.config import load_case

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.openfoam


def test_paper_mesh_outlet_reynolds_number(tmp_path):
    case = ROOT / "cases" / "headbox.toml"
    assert main(["--runs", str(tmp_path), "flow", "--case", str(case), "--quiet", "--np", "2"]) == 0
    s = json.loads((tmp_path / "headbox" / "flow" / "summary.json").read_text())
    c = load_case(case)
    assert s["converged"] and s["turbulence_model"] == "LRR"
    assert 80_000 <= s["cells"] <= 90_000
    assert s["mass_imbalance"] < 1e-3
    # the paper: 0.97e5 on U_max and the outlet half-height (NOTES.md)
    assert s["re_outlet_half_height"] == pytest.approx(0.97e5, rel=0.10)
    u_mean = c.flow.flow_rate / (c.geometry.outlet_height * c.geometry.span)
    assert 1.0 <= s["outlet_umax"] / u_mean <= 1.3
