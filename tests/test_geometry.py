"""The gmsh mesh: structured, wall-graded, refined toward the outlet, named patches."""

import meshio
import numpy as np
import pytest

from geometry.contraction import Contraction, progression, resolution_for
from geometry.mesh import build_mesh
from geometry.patches import PATCHES


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    geom = Contraction()
    res = resolution_for(geom, 3000, 8.0, 3.0)
    out = tmp_path_factory.mktemp("mesh")
    summary = build_mesh(geom, res, out)
    return geom, res, summary, meshio.read(out / "channel.msh"), out


def test_cell_counts_and_patches(coarse):
    geom, res, summary, m, out = coarse
    assert summary["cells"] == res.cells
    assert 2000 < res.cells < 5000
    hexes = sum(len(c.data) for c in m.cells if c.type == "hexahedron")
    assert hexes == res.cells
    names = set(m.field_data)
    assert set(PATCHES) | {"fluid"} <= names
    assert (out / "channel.vtk").is_file()
    text = (out / "channel.msh").read_text()[:200]
    assert "$MeshFormat\n2.2 0 8" in text  # ASCII MSH 2.2 for gmshToFoam


def test_paper_level_has_about_85k_cells():
    res = resolution_for(Contraction(), 85_000, 8.0, 3.0)
    assert abs(res.cells / 85_000 - 1) < 0.05
    for target in (20_000, 40_000, 60_000, 105_000):
        assert abs(resolution_for(Contraction(), target, 8.0, 3.0).cells / target - 1) < 0.08


def test_structured_columns_rays_and_grading(coarse):
    geom, res, summary, m, _ = coarse
    p = m.points[np.isclose(m.points[:, 2], 0.0)]
    xs = np.unique(np.round(p[:, 0], 10))
    assert xs.size == res.n_inlet + res.n_contraction + 1  # vertical grid lines
    col = p[np.isclose(p[:, 0], xs[len(xs) // 2])]
    y = np.sort(col[:, 1])
    assert y.size == 2 * res.n_half + 1
    h = geom.height(xs[len(xs) // 2])
    assert y[0] == pytest.approx(-h / 2) and y[-1] == pytest.approx(h / 2)
    dy = np.diff(y)
    # graded toward both walls: axis cell / wall cell = wall_grading
    assert dy[res.n_half] / dy[-1] == pytest.approx(res.wall_grading, rel=1e-6)
    assert dy[res.n_half - 1] / dy[0] == pytest.approx(res.wall_grading, rel=1e-6)
    # every row follows y = e h(x)
    for x in xs[::7]:
        yc = np.sort(p[np.isclose(p[:, 0], x), 1]) / geom.height(x)
        np.testing.assert_allclose(yc, y / h, atol=1e-9)
    # refined toward the outlet
    dx = np.diff(xs[xs >= 0])
    assert dx[0] / dx[-1] == pytest.approx(res.outlet_refinement, rel=1e-6)
    # all nodes inside the channel
    assert (np.abs(p[:, 1]) <= geom.height(p[:, 0]) / 2 + 1e-12).all()


def test_progression_and_validation():
    assert progression(11, 10.0) ** 10 == pytest.approx(0.1)
    with pytest.raises(ValueError, match="outlet_height"):
        Contraction(outlet_height=0.1)
    with pytest.raises(ValueError, match="length"):
        Contraction(length=0.0)
