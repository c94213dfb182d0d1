"""OpenFOAM files through foamlib: legal files the old hand-written reader failed on, and
exact round trips of every file the pipeline writes."""

from pathlib import Path

import numpy as np
import pytest
from foamlib import FoamFile

from foam_cases.case import write_case, write_reynolds_stress
from foam_cases.foamfile import (
    format_list,
    patch_sizes,
    read_boundary,
    read_boundary_values,
    read_field,
    read_internal_field,
    set_field_values,
    set_patch_types,
    write_field,
)
from geometry.contraction import Contraction
from pipeline.config import load_case

ROOT = Path(__file__).resolve().parents[1]
HEADER = (
    "FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {cls};\n    object {obj};\n}}\n"
)

NESTED_BOUNDARY = (
    HEADER.format(cls="polyBoundaryMesh", obj="boundary")
    + """
3
(
    inlet
    {
        type            patch;
        inGroups        List<word> 1(inflow);
        nFaces          4;
        startFace       10;
    }
    walls
    {
        type            wall;
        // a nested dictionary before nFaces: legal, and it broke the regex reader
        transform       { type unknown; separation (0 0 0); }
        nFaces          8;
        startFace       14;
    }
    outlet
    {
        type            patch;
        nFaces          4;
        startFace       22;
    }
)
"""
)

OWNER = (
    HEADER.format(cls="labelList", obj="owner").replace(
        "object owner;", 'note "nPoints:18 nCells:5 nFaces:26 nInternalFaces:4";\n    object owner;'
    )
    + "\n3\n(\n0\n1\n4\n)\n"
)

UNIFORM_U = (
    HEADER.format(cls="volVectorField", obj="U")
    + """
dimensions      [0 1 -1 0 0 0 0];
internalField   uniform (2.35 0 0);
boundaryField
{
    inlet   { type fixedValue; value uniform (2.35 0 0); }
    outlet  { type inletOutlet; inletValue uniform (0 0 0); value uniform (14.8 0 0); }
    walls   { type noSlip; }
}
"""
)


@pytest.fixture
def tiny_case(tmp_path):
    poly = tmp_path / "constant" / "polyMesh"
    poly.mkdir(parents=True)
    (poly / "boundary").write_text(NESTED_BOUNDARY)
    (poly / "owner").write_text(OWNER)
    (tmp_path / "0").mkdir()
    (tmp_path / "0" / "U").write_text(UNIFORM_U)
    return tmp_path


def test_nested_boundary_dictionary(tiny_case):
    assert patch_sizes(tiny_case) == {"inlet": 4, "walls": 8, "outlet": 4}
    set_patch_types(tiny_case, {"inlet": "wall"})
    patches = dict(read_boundary(tiny_case))
    assert patches["inlet"]["type"] == "wall" and patches["walls"]["transform"]["type"] == "unknown"
    assert patch_sizes(tiny_case) == {"inlet": 4, "walls": 8, "outlet": 4}
    with pytest.raises(ValueError, match="no patch"):
        set_patch_types(tiny_case, {"nozzle": "wall"})


def test_uniform_internal_field_is_expanded(tiny_case):
    u = read_internal_field(tiny_case / "0" / "U")  # cell count from polyMesh/owner
    assert u.shape == (5, 3) and np.all(u == [2.35, 0.0, 0.0])
    out = read_boundary_values(tiny_case / "0" / "U", "outlet", 4, 3)
    assert out.shape == (4, 3) and np.all(out[:, 0] == 14.8)
    assert np.all(read_boundary_values(tiny_case / "0" / "U", "walls", 8, 3) == 0.0)
    # parsed once: the same values as the per-patch reads
    internal, faces = read_field(tiny_case / "0" / "U", {"outlet": 4, "walls": 8})
    assert np.array_equal(internal, u) and np.array_equal(faces["outlet"], out)
    assert faces["walls"].shape == (8, 3) and np.all(faces["walls"] == 0.0)


def test_read_field_gives_each_patch_its_own_values(tmp_path):
    rng = np.random.default_rng(3)
    vals = rng.normal(size=(5, 6))
    path = tmp_path / "0" / "R"
    path.parent.mkdir()
    bnd = {
        "inlet": {"type": "fixedValue", "value": vals[:2]},
        "outlet": {"type": "calculated", "value": vals[3:]},
        "walls": {"type": "noSlip"},
    }
    write_field(path, "volSymmTensorField", "[0 2 -2 0 0 0 0]", vals, bnd)
    internal, faces = read_field(path, {"inlet": 2, "outlet": 2, "walls": 3})
    assert np.array_equal(internal, vals)
    assert np.array_equal(faces["inlet"], vals[:2]) and np.array_equal(faces["outlet"], vals[3:])
    assert np.array_equal(faces["walls"], np.zeros((3, 6)))
    with pytest.raises(ValueError, match="no patch"):
        read_field(path, {"nozzle": 1})


def test_doubles_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(1)
    vals = rng.normal(size=(7, 6)) * 10.0 ** rng.integers(-300, 300, size=(7, 6))
    path = tmp_path / "0" / "R"
    path.parent.mkdir()
    bnd = {"inlet": {"type": "fixedValue", "value": vals[:2]}, "walls": {"type": "noSlip"}}
    write_field(path, "volSymmTensorField", "[0 2 -2 0 0 0 0]", vals, bnd)
    assert np.array_equal(read_internal_field(path), vals)  # bit for bit
    assert np.array_equal(read_boundary_values(path, "inlet", 2, 6), vals[:2])
    assert FoamFile(path)["FoamFile"]["class"] == "volSymmTensorField"
    assert "nonuniform List<vector> 2" in format_list(vals[:2, :3], "vector")


def test_pipeline_case_files_round_trip(tmp_path):
    case = load_case(ROOT / "cases" / "smoke.toml")
    x = np.linspace(-0.1, 0.7, 9)
    centres = np.column_stack([x, 0 * x, 0 * x + 5e-4])
    write_case(tmp_path, case, "kEpsilon", "eddy", end_time=100, centres=centres)
    for sub in ("system", "constant", "0"):
        for f in (tmp_path / sub).iterdir():
            assert FoamFile(f).as_dict(), f  # every file the pipeline writes parses
    ctrl = FoamFile(tmp_path / "system" / "controlDict")
    assert ctrl["endTime"] == 100 and ctrl["application"] == "simpleFoam"
    u = read_internal_field(tmp_path / "0" / "U")
    ideal = Contraction.from_case(case.geometry).mean_velocity(case.flow.flow_rate, x)
    np.testing.assert_array_equal(u[:, 0], ideal)  # exactly what was written
    # the Reynolds-stress field from the eddy-viscosity run's turbulenceProperties:R
    r = np.abs(np.random.default_rng(2).normal(size=(9, 6)))
    src = tmp_path / "0" / "turbulenceProperties:R"
    write_field(
        src,
        "volSymmTensorField",
        "[0 2 -2 0 0 0 0]",
        r,
        {"inlet": {"type": "calculated", "value": r[:1]}},
    )
    write_reynolds_stress(tmp_path / "0", case)
    assert not src.exists()
    assert np.array_equal(read_internal_field(tmp_path / "0" / "R"), r)
    inlet = read_boundary_values(tmp_path / "0" / "R", "inlet", 3, 6)
    assert inlet[0, 0] == inlet[0, 3] == inlet[0, 5] > 0 and inlet[0, 1] == 0


def test_set_field_values_writes_every_list_binary(tmp_path):
    """The fields the pipeline edits for OpenFOAM go binary, lists kept from the file too
    (an ASCII list in a binary-format file is what OpenFOAM then fails to read)."""
    rng = np.random.default_rng(4)
    path = tmp_path / "0" / "U"
    path.parent.mkdir()
    kept = rng.normal(size=(4, 3))
    path.write_text(
        HEADER.format(cls="volVectorField", obj="U")
        + "dimensions [0 1 -1 0 0 0 0];\ninternalField uniform (1 0 0);\nboundaryField\n{\n"
        + "    inlet { type fixedValue; value uniform (2 0 0); }\n"
        + "    outlet { type inletOutlet; inletValue uniform (0 0 0); value nonuniform "
        + "List<vector> 4("
        + " ".join("({!r} {!r} {!r})".format(*row) for row in kept.tolist())
        + "); }\n    walls { type noSlip; }\n}\n"
    )
    internal = rng.normal(size=(5, 3)) * 1e-3
    inlet = rng.normal(size=(4, 3))
    ascii_text = path.read_bytes()
    with pytest.raises(ValueError, match="no patch"):
        set_field_values(path, internal, {"nozzle": inlet})
    assert path.read_bytes() == ascii_text  # refused before anything was changed
    set_field_values(path, internal, {"inlet": inlet})
    assert FoamFile(path)["FoamFile"]["format"] == "binary"
    got, faces = read_field(path, {"inlet": 4, "outlet": 4, "walls": 8})
    assert np.array_equal(got, internal) and np.array_equal(faces["inlet"], inlet)
    assert np.array_equal(faces["outlet"], kept)  # bit for bit
    raw = path.read_bytes()
    assert kept.tobytes() in raw and internal.tobytes() in raw and inlet.tobytes() in raw
