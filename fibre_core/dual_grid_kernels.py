"""Compiled location and bilinear interpolation on the dual grid of a structured channel
mesh (numba kernels of :mod:`fibre_core.interpolate`, which holds the grid and the flow).

A point is located in ``O(log n)`` (binary search in x, then in ``e = y / h(x)``; O(1)
from the cell of the previous call) and interpolated bilinearly in the isoparametric
coordinates of its dual quad (a Newton inversion of the bilinear map where the cell is
not a tensor cell). The velocity gradient is the exact derivative of that interpolant.
"""

from __future__ import annotations

from numba import njit

#: Newton step (in the isoparametric s, t) below which the inversion of a cell's bilinear
#: map has converged (see :func:`_locate`).
NEWTON_STEP_TOL = 1e-9


@njit(cache=True, error_model="numpy")
def _search(arr, v):
    """Index i with arr[i] <= v < arr[i+1], clamped to [0, len - 2]."""
    lo = 0
    hi = arr.shape[0] - 1
    if v <= arr[0]:
        return 0
    if v >= arr[hi]:
        return hi - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if arr[mid] <= v:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def interval(arr, v, guess):
    """Index i with arr[i] <= v < arr[i+1] of an increasing ``arr``, clamped to [0, len - 2]
    (as :func:`_search`), trying ``guess`` and its neighbours first (O(1) when coherent:
    the next sphere of a chain, the same point one step later). The mesh columns here,
    the wall segments in :mod:`fibre_core.contact`."""
    last = arr.shape[0] - 2
    if 0 <= guess <= last and arr[guess] <= v < arr[guess + 1]:
        return guess
    if 0 <= guess < last and arr[guess + 1] <= v < arr[guess + 2]:
        return guess + 1
    if 1 <= guess <= last and arr[guess - 1] <= v < arr[guess]:
        return guess - 1
    return _search(arr, v)


@njit(cache=True, inline="always", error_model="numpy")
def _locate(xcol, ecol, px, py, xn, hn, x, y, gi, gj, rec, tensor):
    """Dual cell (i, j), isoparametric (s, t) and Jacobian of the point (x, y).

    ``gi``, ``gj``: guesses (the cell of the previous call for this point). ``rec``:
    precomputed reciprocals (see :func:`_reciprocals`). ``tensor[i, j]``: the cell's
    bilinear map is exactly (x, e) -> (x, e h(x)), so (s, t) need no Newton iteration.
    """
    x = min(max(x, xcol[0]), xcol[-1])
    i = interval(xcol, x, gi)
    # the mesh node interval holding x: dual column i spans centroid i-1 .. centroid i
    m = i - 1 if (i >= 1 and x < xn[i]) else i
    m = min(max(m, 0), xn.shape[0] - 2)
    h = hn[m] + (x - xn[m]) * rec[2, m]
    e = y / h
    j = interval(ecol, e, gj)
    s = (x - xcol[i]) * rec[0, i]
    t = (e - ecol[j]) * rec[1, j]
    x00, y00 = px[i, j], py[i, j]
    x10, y10 = px[i + 1, j], py[i + 1, j]
    x01, y01 = px[i, j + 1], py[i, j + 1]
    x11, y11 = px[i + 1, j + 1], py[i + 1, j + 1]
    if tensor[i, j]:
        jxs = (1 - t) * (x10 - x00) + t * (x11 - x01)
        jxt = (1 - s) * (x01 - x00) + s * (x11 - x10)
        jys = (1 - t) * (y10 - y00) + t * (y11 - y01)
        jyt = (1 - s) * (y01 - y00) + s * (y11 - y10)
        return i, j, s, t, jxs, jxt, jys, jyt
    # Newton on the bilinear map (boundary rows, the column across the inlet kink). It
    # stops once a step is below NEWTON_STEP_TOL: the error left after that step is of
    # its square (quadratic convergence), far below round-off. A tolerance of 1e-12 sat
    # under the round-off floor of (s, t) (~1e-11 for 0.1 m coordinates in 1e-4 m cells):
    # 38 % of the points in the paper field's wall rows spun to the 8-iteration cap,
    # 4.8 iterations on average; 2.0 now (a sample of 2,637 wall-row points).
    jxs = jxt = jys = jyt = 0.0
    for _ in range(8):
        jxs = (1 - t) * (x10 - x00) + t * (x11 - x01)
        jxt = (1 - s) * (x01 - x00) + s * (x11 - x10)
        jys = (1 - t) * (y10 - y00) + t * (y11 - y01)
        jyt = (1 - s) * (y01 - y00) + s * (y11 - y10)
        rx = x - ((1 - s) * (1 - t) * x00 + s * (1 - t) * x10 + (1 - s) * t * x01 + s * t * x11)
        ry = y - ((1 - s) * (1 - t) * y00 + s * (1 - t) * y10 + (1 - s) * t * y01 + s * t * y11)
        inv = 1.0 / (jxs * jyt - jxt * jys)
        ds = (jyt * rx - jxt * ry) * inv
        dt = (-jys * rx + jxs * ry) * inv
        s += ds
        t += dt
        if abs(ds) + abs(dt) < NEWTON_STEP_TOL:
            break
    return i, j, s, t, jxs, jxt, jys, jyt


@njit(cache=True, inline="always", error_model="numpy")
def _bilinear(vals, i, j, c, s, t, jxs, jxt, jys, jyt, inv):
    """Component ``c`` of ``vals (nX, nE, ncomp)`` in dual cell (i, j) at (s, t): the
    bilinear value and its exact x and y derivatives (``inv`` = 1 / det J)."""
    v00 = vals[i, j, c]
    v10 = vals[i + 1, j, c]
    v01 = vals[i, j + 1, c]
    v11 = vals[i + 1, j + 1, c]
    v = (1 - s) * (1 - t) * v00 + s * (1 - t) * v10 + (1 - s) * t * v01 + s * t * v11
    dvs = (1 - t) * (v10 - v00) + t * (v11 - v01)
    dvt = (1 - s) * (v01 - v00) + s * (v11 - v10)
    # [dv/dx, dv/dy] = [dv/ds, dv/dt] J^-1, J = [[jxs, jxt], [jys, jyt]]
    return v, (dvs * jyt - dvt * jys) * inv, (-dvs * jxt + dvt * jxs) * inv


@njit(cache=True, error_model="numpy")
def _interp_kernel(points, xcol, ecol, px, py, vals, xn, hn, out_v, out_g, rec, tensor):
    """Bilinear values ``out_v (n, ncomp)`` of ``vals (nX, nE, ncomp)`` at ``points`` and
    the exact gradient of the interpolant ``out_g (n, ncomp, 2)`` (d/dx, d/dy)."""
    nv = vals.shape[2]
    i = j = 0
    for k in range(points.shape[0]):
        i, j, s, t, jxs, jxt, jys, jyt = _locate(
            xcol, ecol, px, py, xn, hn, points[k, 0], points[k, 1], i, j, rec, tensor
        )
        inv = 1.0 / (jxs * jyt - jxt * jys)
        for c in range(nv):
            out_v[k, c], out_g[k, c, 0], out_g[k, c, 1] = _bilinear(
                vals, i, j, c, s, t, jxs, jxt, jys, jyt, inv
            )


@njit(cache=True, error_model="numpy")
def _velocity_kernel(points, xcol, ecol, px, py, uv, xn, hn, u, grad, hint, rec, tensor):
    """2D velocity ``u (n, 3)`` and its exact interpolant gradient ``grad (n, 3, 3)``.

    ``hint (>= n, 2)``: the cells found for the same points last time (updated).
    """
    for k in range(points.shape[0]):
        i, j, s, t, jxs, jxt, jys, jyt = _locate(
            xcol,
            ecol,
            px,
            py,
            xn,
            hn,
            points[k, 0],
            points[k, 1],
            hint[k, 0],
            hint[k, 1],
            rec,
            tensor,
        )
        hint[k, 0] = i
        hint[k, 1] = j
        inv = 1.0 / (jxs * jyt - jxt * jys)
        for c in range(2):
            u[k, c], grad[k, c, 0], grad[k, c, 1] = _bilinear(
                uv, i, j, c, s, t, jxs, jxt, jys, jyt, inv
            )
            grad[k, c, 2] = 0.0
        u[k, 2] = 0.0
        for c in range(3):
            grad[k, 2, c] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def inside_channel(xn, hn, x, y, radius, guess):
    """Whether a sphere at (x, y) is inside the walls, ``|y| + radius <= h(x)/2`` (``h``
    linear between the node columns ``xn``, constant beyond them), and the node interval
    of x (the next ``guess``)."""
    xc = min(max(x, xn[0]), xn[-1])
    m = interval(xn, xc, guess)
    h = hn[m] + (xc - xn[m]) / (xn[m + 1] - xn[m]) * (hn[m + 1] - hn[m])
    return abs(y) + radius <= 0.5 * h, m


@njit(cache=True, error_model="numpy")
def _contains_kernel(points, xn, hn, radius, out, hint):
    """:func:`inside_channel` of every point; ``hint``: last mesh column of each."""
    for k in range(points.shape[0]):
        out[k], hint[k] = inside_channel(xn, hn, points[k, 0], points[k, 1], radius, hint[k])
