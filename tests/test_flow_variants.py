"""Flow stage variants on the coarse mesh through real OpenFOAM: models, MPI, inlet profile,
and a broken mesh that checkMesh must reject."""

import json
from pathlib import Path

import numpy as np
import pytest

from foam_cases.case import write_case
from foam_cases.foamfile import patch_sizes, read_boundary_values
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
    # flow only: the fibres' turbulent dispersion would demand a Reynolds-stress model
    text = text.replace('turbulent_dispersion = ["rigid"]', "turbulent_dispersion = []")
    case.write_text(text.replace("[flow]\n", "[flow]\n" + flow_keys))
    code = main(["--runs", str(tmp_path), "flow", "--case", str(case), "--quiet", *args])
    assert code == 0
    return json.loads((tmp_path / "v" / "flow" / "summary.json").read_text())


def test_komega_sst_converges(tmp_path):
    s = flow_summary(tmp_path, "--model", "kOmegaSST")
    assert s["converged"] and s["turbulence_model"] == "kOmegaSST"
    assert s["mass_imbalance"] < 1e-3
    assert 1.0 <= s["outlet_umax_over_umean"] <= 1.3
    assert s["core_divergence"]["p90"] < 0.05


def test_ssg_odd_even_oscillations_on_the_coarse_mesh_are_rejected(tmp_path, capsys):
    # SSG converges on the coarse mesh only with couplingFactor 0.5, and its cross-stream
    # velocity then checkerboards: the stage must refuse to pass that field on
    tmp_path.mkdir(parents=True, exist_ok=True)
    case = tmp_path / "v.toml"
    text = SMOKE.read_text().replace('name = "smoke"', 'name = "v"')
    case.write_text(text.replace('turbulent_dispersion = ["rigid"]', "turbulent_dispersion = []"))
    code = main(["--runs", str(tmp_path), "flow", "--case", str(case), "--quiet", "--model", "SSG"])
    assert code == 1
    assert "odd-even" in capsys.readouterr().err
    assert not (tmp_path / "v" / "flow").exists()
    text = tmp_path / "v" / "flow.failed" / "case" / "constant" / "turbulenceProperties"
    assert "couplingFactor 0.5" in text.read_text()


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
    case_dir = tmp_path / "v" / "flow" / "case"
    u_in = read_boundary_values(case_dir / "0" / "U", "inlet", patch_sizes(case_dir)["inlet"], 3)
    assert u_in[:, 0].max() / u_in[:, 0].min() > 1.4  # the profile (1.2 - 0.4 y*^2), not uniform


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
