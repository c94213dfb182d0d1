"""Flow stage variants on the coarse mesh through real OpenFOAM: models, MPI, inlet profile,
and a broken mesh that checkMesh must reject."""

import json
from pathlib import Path

import numpy as np
import pytest

from foam_cases.case import write_case
from foam_cases.solve import OpenFOAMError, check_mesh, import_mesh
from geometry.contraction import Contraction, resolution_for
from geometry.mesh import build_mesh
from pipeline.cli import main
from pipeline.config import build_case

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "cases" / "smoke.toml"
pytestmark = pytest.mark.openfoam


def flow_summary(tmp_path, *args, flow_keys=""):
    tmp_path.mkdir(parents=True, exist_ok=True)
    case = tmp_path / "v.toml"
    text = SMOKE.read_text().replace('name = "smoke"', 'name = "v"')
    case.write_text(text.replace("[flow]\n", "[flow]\n" + flow_keys))
    code = main(["--runs", str(tmp_path), "flow", "--case", str(case), "--quiet", *args])
    assert code == 0
    return json.loads((tmp_path / "v" / "flow" / "summary.json").read_text())


@pytest.mark.parametrize("model", ["SSG", "kOmegaSST"])
def test_other_turbulence_models_converge(tmp_path, model):
    s = flow_summary(tmp_path, "--model", model)
    assert s["converged"] and s["turbulence_model"] == model
    assert s["mass_imbalance"] < 1e-3
    assert 1.0 <= s["outlet_umax_over_umean"] <= 1.3
    if model == "SSG":
        text = (tmp_path / "v" / "flow" / "case" / "constant" / "turbulenceProperties").read_text()
        assert "couplingFactor 0.5" in text


def test_parallel_run_matches_serial(tmp_path):
    par = flow_summary(tmp_path / "p", "--np", "2")
    ser = flow_summary(tmp_path / "s", "--np", "1")
    assert par["n_procs"] == 2 and par["converged"]
    log = (tmp_path / "p" / "v" / "flow" / "case" / "log.LRR").read_text()
    assert "nProcs : 2" in log
    assert not list((tmp_path / "p" / "v" / "flow" / "case").glob("processor*"))
    assert par["outlet_umax"] == pytest.approx(ser["outlet_umax"], rel=2e-3)


def test_tabulated_inlet_profile(tmp_path):
    prof = tmp_path / "inlet.csv"
    y = np.linspace(-1, 1, 41)
    prof.write_text("y_star,u_star\n" + "\n".join(f"{a},{1.2 - 0.4 * a**2}" for a in y))
    s = flow_summary(tmp_path, "--model", "kEpsilon", flow_keys=f'inlet_profile = "{prof}"\n')
    assert s["converged"] and s["mass_imbalance"] < 1e-3
    assert s["q_in_m3_s"] == pytest.approx(0.024, rel=1e-3)  # the profile carries Q
    u = (tmp_path / "v" / "flow" / "case" / "0" / "U").read_text()
    inlet = u[u.index("inlet") : u.index("outlet")]
    assert "nonuniform List<vector>" in inlet


def test_broken_mesh_fails_check_mesh(tmp_path):
    geom = Contraction()
    build_mesh(geom, resolution_for(geom, 3000, 8.0, 3.0), tmp_path / "m")
    case = tmp_path / "c"
    case.mkdir()
    write_case(case, build_case({"mesh": {"level": "coarse"}}), "kEpsilon", "eddy", end_time=1)
    import_mesh(tmp_path / "m" / "channel.msh", case)  # a good mesh passes
    pts = case / "constant" / "polyMesh" / "points"
    lines = pts.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("(0.35"))
    lines[k] = "(0.35 0.2 0)"  # drag one node far outside the channel: inverted cells
    pts.write_text("\n".join(lines) + "\n")
    with pytest.raises(OpenFOAMError, match="checkMesh failed"):
        check_mesh(case)
