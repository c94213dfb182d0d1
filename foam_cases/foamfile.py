"""Minimal reading and writing of ASCII OpenFOAM field files (lists of values)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

_NONUNIFORM = re.compile(r"nonuniform\s+List<(\w+)>\s*(\d+)\s*\(", re.S)
_NCOMP = {"scalar": 1, "vector": 3, "symmTensor": 6, "tensor": 9}


def _parse_list(text: str, start: int, kind: str, count: int) -> tuple[np.ndarray, int]:
    """Parse ``count`` values of ``kind`` starting after the opening parenthesis at ``start``."""
    ncomp = _NCOMP[kind]
    if ncomp == 1:
        end = text.index(")", start)
        body = text[start:end]
    else:
        # find the closing parenthesis of the list: count depth
        depth = 1
        i = start
        while depth:
            c = text[i]
            if c == "(":
                depth += 1
            elif c == ")":
                depth -= 1
            i += 1
        end = i - 1
        body = text[start:end].replace("(", " ").replace(")", " ")
    vals = np.array(body.split(), dtype=float)
    if vals.size != count * ncomp:
        raise ValueError(f"expected {count} {kind} values, found {vals.size / ncomp}")
    return vals.reshape(count, ncomp) if ncomp > 1 else vals, end


def read_internal_field(path: Path) -> np.ndarray:
    """Values of ``internalField`` (uniform fields are not expanded: raises)."""
    text = Path(path).read_text()
    i = text.index("internalField")
    m = (
        _NONUNIFORM.match(text, text.index("nonuniform", i))
        if "nonuniform" in text[i : i + 40]
        else None
    )
    if m is None:
        raise ValueError(f"{path}: internalField is not a nonuniform list")
    vals, _ = _parse_list(text, m.end(), m.group(1), int(m.group(2)))
    return vals


def format_list(values: np.ndarray, kind: str) -> str:
    """``nonuniform List<kind> N ( ... )`` text of an (N,) or (N, ncomp) array."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    if kind == "scalar":
        body = "\n".join(f"{v:.17g}" for v in values)
    else:
        body = "\n".join("(" + " ".join(f"{c:.17g}" for c in row) + ")" for row in values)
    return f"nonuniform List<{kind}>\n{n}\n(\n{body}\n)"


def internal_field_text(path: Path) -> str:
    """The raw text of the ``internalField`` entry (without the keyword and ``;``)."""
    text = Path(path).read_text()
    i = text.index("internalField") + len("internalField")
    j = text.index("boundaryField", i)
    return text[i : text.rindex(";", i, j)].strip()


_UNIFORM = re.compile(r"uniform\s+(\([^)]*\)|[-+0-9.eE]+)")


def patch_sizes(case_dir: Path) -> dict[str, int]:
    """``{patch: nFaces}`` from ``constant/polyMesh/boundary``."""
    text = (Path(case_dir) / "constant" / "polyMesh" / "boundary").read_text()
    return {
        m.group(1): int(m.group(2)) for m in re.finditer(r"(\w+)\s*\{[^}]*?nFaces\s+(\d+);", text)
    }


def read_points(case_dir: Path) -> np.ndarray:
    """Mesh points ``(n, 3)`` (m) from ``constant/polyMesh/points`` (ASCII)."""
    text = (Path(case_dir) / "constant" / "polyMesh" / "points").read_text()
    body = text[text.index("}") + 1 :]
    m = re.search(r"(\d+)\s*\(", body)
    if m is None:
        raise ValueError(f"{case_dir}: cannot read polyMesh/points")
    vals, _ = _parse_list(body, m.end(), "vector", int(m.group(1)))
    return vals


def read_boundary_values(path: Path, patch: str, n_faces: int, ncomp: int) -> np.ndarray:
    """Face values of ``patch``: its ``value`` entry (uniform or a list), zero for noSlip."""
    text = Path(path).read_text()
    b = text.index("boundaryField")
    p = re.search(r"\b" + re.escape(patch) + r"\s*\{", text[b:])
    if p is None:
        raise ValueError(f"{path}: no patch {patch}")
    start = b + p.end()
    end = text.index("}", start)
    block = text[start:end]
    shape = (n_faces, ncomp) if ncomp > 1 else (n_faces,)
    if re.search(r"type\s+noSlip;", block):
        return np.zeros(shape)
    v = re.search(r"\bvalue\s+", block)
    if v is None:
        raise ValueError(f"{path}: patch {patch} has no value")
    rest = text[start + v.end() :]
    if rest.startswith("nonuniform"):
        m = _NONUNIFORM.match(rest)
        vals, _ = _parse_list(rest, m.end(), m.group(1), int(m.group(2)))
        return vals
    m = _UNIFORM.match(rest)
    if m is None:
        raise ValueError(f"{path}: cannot read the value of patch {patch}")
    one = np.array(m.group(1).strip("()").split(), dtype=float)
    return np.broadcast_to(one if ncomp > 1 else one[0], shape).copy()
