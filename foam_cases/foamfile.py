"""Read and write the OpenFOAM files of a case with foamlib (https://github.com/gerlero/foamlib).

Every OpenFOAM file the pipeline reads or edits goes through these functions:
fields (``internalField`` uniform or a list, ``boundaryField`` with any nesting),
``constant/polyMesh/boundary`` and ``points``. foamlib parses ASCII numbers to
float64 exactly, so nothing is lost from OpenFOAM to the fibre core. The fields the
pipeline writes for OpenFOAM (the initial velocity, the Reynolds stresses handed from the
eddy-viscosity run to the Reynolds-stress run) are written in OpenFOAM's binary format, so
nothing is lost the other way either: OpenFOAM v1912's own ASCII parser is not correctly
rounded (reading foamlib's ``repr`` text of the paper case's velocity, 15 of 89,204 cells
came out 1 ulp off), and the binary lists take 0.02 s to write instead of 3 s for the paper
mesh's 89,204 stress tensors. The solvers write their results in the case's
``writeFormat`` (ASCII).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile, FoamFile

_NCOMP = {"scalar": 1, "vector": 3, "symmTensor": 6, "tensor": 9}


def _case_of(field_path: Path) -> Path:
    """The case folder of ``<case>/<time>/<field>``."""
    return Path(field_path).resolve().parent.parent


def n_cells(case_dir: Path) -> int:
    """Number of cells of the mesh in ``case_dir`` (from ``polyMesh/owner``)."""
    owner = FoamFile(Path(case_dir) / "constant" / "polyMesh" / "owner")
    note = owner["FoamFile"].get("note", "")
    m = re.search(r"nCells:\s*(\d+)", str(note))
    if m:
        return int(m.group(1))
    return int(np.max(owner[None])) + 1


def read_internal_field(path: Path, n: int | None = None) -> np.ndarray:
    """Values of ``internalField`` (m, m/s, ...): ``(n_cells,)`` or ``(n_cells, ncomp)``.

    A uniform field is expanded to the number of cells (``n``, or read from the
    case's ``polyMesh/owner``).
    """
    return _internal_values(FoamFieldFile(path), path, n)


def _internal_values(f: FoamFieldFile, path: Path, n: int | None) -> np.ndarray:
    """:func:`read_internal_field` of the parsed file ``f`` (of ``path``)."""
    arr = np.asarray(f.internal_field, dtype=float)
    if arr.ndim == 2:
        return arr
    # a 1D array is a scalar list or one uniform vector/tensor: ambiguous for 3, 6, 9
    if arr.ndim == 1 and (arr.size not in (3, 6, 9) or _is_list(path)):
        return arr
    if n is None:
        n = n_cells(_case_of(path))
    return np.broadcast_to(arr, (n, *arr.shape)).copy()


def _is_list(path: Path) -> bool:
    """True if ``internalField`` of ``path`` is a ``nonuniform`` list."""
    head = Path(path).read_text(errors="replace")
    i = head.find("internalField")
    return "nonuniform" in head[i : i + 60]


def patch_sizes(case_dir: Path) -> dict[str, int]:
    """``{patch: nFaces}`` from ``constant/polyMesh/boundary``."""
    return {name: int(d["nFaces"]) for name, d in read_boundary(case_dir)}


def read_boundary(case_dir: Path) -> list[tuple[str, dict]]:
    """The patches of ``constant/polyMesh/boundary`` as ``[(name, {entry: value})]``."""
    data = FoamFile(Path(case_dir) / "constant" / "polyMesh" / "boundary")[None]
    if isinstance(data, tuple) and len(data) == 2 and isinstance(data[0], int):
        data = data[1]  # "N ( ... )" with the count first
    return [(str(name), dict(d)) for name, d in data]


def set_patch_types(case_dir: Path, types: dict[str, str]) -> None:
    """Set the ``type`` of the named patches (and drop gmshToFoam's ``physicalType``)."""
    f = FoamFile(Path(case_dir) / "constant" / "polyMesh" / "boundary")
    patches = read_boundary(case_dir)
    missing = set(types) - {n for n, _ in patches}
    if missing:
        raise ValueError(f"{case_dir}: no patch {sorted(missing)} in polyMesh/boundary")
    out = []
    for name, d in patches:
        if name in types:
            d = {k: v for k, v in d.items() if k != "physicalType"}
            d["type"] = types[name]
        out.append((name, d))
    f[None] = out


def read_points(case_dir: Path) -> np.ndarray:
    """Mesh points ``(n, 3)`` (m) from ``constant/polyMesh/points``."""
    pts = np.asarray(FoamFile(Path(case_dir) / "constant" / "polyMesh" / "points")[None], float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{case_dir}: cannot read polyMesh/points")
    return pts


def read_boundary_values(path: Path, patch: str, n_faces: int, ncomp: int) -> np.ndarray:
    """Face values of ``patch``: its ``value`` entry (uniform or a list), zero for noSlip."""
    return _patch_values(FoamFieldFile(path).boundary_field, path, patch, n_faces, ncomp)


def read_field(path: Path, patches: dict[str, int], n: int | None = None):
    """``(internal, {patch: face values})`` of a field file, parsed once (a call of
    :func:`read_internal_field` and of :func:`read_boundary_values` per patch parses the
    whole file each time: ~0.3 s for a field of the paper mesh). ``patches``: ``{name:
    nFaces}``; the number of components is the internal field's."""
    f = FoamFieldFile(path)
    internal = _internal_values(f, path, n)
    ncomp = internal.shape[1] if internal.ndim == 2 else 1
    bf = f.boundary_field
    return internal, {p: _patch_values(bf, path, p, m, ncomp) for p, m in patches.items()}


def _patch_values(bf, path: Path, patch: str, n_faces: int, ncomp: int) -> np.ndarray:
    """:func:`read_boundary_values` of the parsed ``boundaryField`` ``bf``."""
    if patch not in bf:
        raise ValueError(f"{path}: no patch {patch}")
    entry = bf[patch]
    shape = (n_faces, ncomp) if ncomp > 1 else (n_faces,)
    if entry.get("type") == "noSlip":
        return np.zeros(shape)
    if "value" not in entry:
        raise ValueError(f"{path}: patch {patch} has no value")
    arr = np.asarray(entry["value"], dtype=float)
    if arr.shape == shape:
        return arr.copy()
    if arr.ndim == 0 or (ncomp > 1 and arr.shape == (ncomp,)):
        return np.broadcast_to(arr, shape).copy()
    raise ValueError(f"{path}: patch {patch}: value of shape {arr.shape}, expected {shape}")


def set_field_values(
    path: Path, internal=None, patches: dict[str, np.ndarray] | None = None
) -> None:
    """Set ``internalField`` and the ``value`` of some patches of an existing field file
    (rewritten in binary format, see the module's docstring)."""
    patches = patches or {}
    with FoamFieldFile(path) as f:
        # every check before the first change: foamlib writes the changes made so far
        # when the block is left, by an exception too
        missing = set(patches) - set(f.boundary_field)
        if missing:
            raise ValueError(f"{path}: no patch {sorted(missing)}")
        scalar = "Scalar" in str(f["FoamFile"].get("class", ""))
        kept = []  # lists kept from the file: rewritten, so that they are binary as well
        for patch, entries in f.boundary_field.items():
            for key, value in entries.items():
                if isinstance(value, np.ndarray) and (value.ndim == 2 or scalar):
                    if value.ndim == 1 and value.size in (3, 6, 9):
                        raise ValueError(
                            f"{path}: patch {patch}: a scalar list of "
                            f"{value.size} values reads as a uniform tensor"
                        )
                    kept.append((patch, key, value))
        f["FoamFile"]["format"] = "binary"
        # the internal field is assigned either way, so that a list there is binary too
        f.internal_field = (
            np.asarray(internal, dtype=float) if internal is not None else f.internal_field
        )
        for patch, key, value in kept:
            f.boundary_field[patch][key] = value
        for patch, value in patches.items():
            f.boundary_field[patch]["value"] = np.asarray(value, dtype=float)


def write_field(path: Path, cls: str, dimensions: str, internal, boundary: dict[str, dict]) -> None:
    """A new field file: ``class`` (``volSymmTensorField``, ...), dimensions, values, patches
    (binary format, see the module's docstring)."""
    path = Path(path)
    path.unlink(missing_ok=True)
    with FoamFieldFile(path) as f:
        f["FoamFile"] = {
            "version": 2.0,
            "format": "binary",
            "class": cls,
            "object": path.name,
        }
        f.dimensions = FoamFile.DimensionSet(*_dimensions(dimensions))
        f.internal_field = internal
        f.boundary_field = boundary


def _dimensions(text: str) -> list[float]:
    vals = [float(v) for v in text.strip("[] ").split()]
    if len(vals) != 7:
        raise ValueError(f"dimensions {text!r}: need 7 exponents")
    return vals


def format_list(values: np.ndarray, kind: str) -> str:
    """``nonuniform List<kind> N (...)`` text of an ``(N,)`` or ``(N, ncomp)`` array."""
    values = np.asarray(values, dtype=float)
    if values.ndim != (1 if _NCOMP[kind] == 1 else 2):
        raise ValueError(f"format_list: {values.shape} is not a list of {kind}")
    text = FoamFile.dumps({"internalField": values}, ensure_header=False).decode()
    return text[text.index("nonuniform") : text.rindex(";")]
