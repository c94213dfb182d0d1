"""Block-tridiagonal sweeps of the flexible chain (numba): block Thomas on the cells
``[omega_i, Xs_i]`` of :func:`fibre_core.flexible.flexible_step` (its conventions).

``_sweep_planar``: the exactly split in-plane 3x3-block half of a planar chain;
``_sweep_full``: the 6x6 blocks of an out-of-plane chain; ``_sweep_tensor``: the 6x6
blocks with a sphere coefficient *tensor* (the chain pressed on a wall).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import _solve_inplace


@njit(cache=True, inline="always", error_model="numpy")
def _fill_cross(mat, r0, c0, z, sign):
    """``mat[r0:r0+3, c0:c0+3] = sign * [z]x`` (the cross-product matrix)."""
    mat[r0, c0] = 0.0
    mat[r0, c0 + 1] = -sign * z[2]
    mat[r0, c0 + 2] = sign * z[1]
    mat[r0 + 1, c0] = sign * z[2]
    mat[r0 + 1, c0 + 1] = 0.0
    mat[r0 + 1, c0 + 2] = -sign * z[0]
    mat[r0 + 2, c0] = -sign * z[1]
    mat[r0 + 2, c0 + 1] = sign * z[0]
    mat[r0 + 2, c0 + 2] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _fill_proj(mat, r0, c0, t, scale):
    """``mat[r0:r0+3, c0:c0+3] += scale * (I - t t^T)``."""
    for r in range(3):
        for c in range(3):
            mat[r0 + r, c0 + c] += scale * ((1.0 if r == c else 0.0) - t[r] * t[c])


@njit(cache=True, inline="always", error_model="numpy")
def _block_back(qs, y, n, m, off):
    """Block Thomas, backward: ``y_i = g_i - Q_i y_{i+1}`` into ``y[:, off:off + m]``, from
    ``qs[i] = [Q_i | g_i]`` (``Q_i`` in ``qs[i, :m, :m]``, ``g_i`` in ``qs[i, :m, m]``)."""
    for r in range(m):
        y[n - 1, off + r] = qs[n - 1, r, m]
    for i in range(n - 2, -1, -1):
        qi = qs[i]
        for r in range(m):
            acc = qi[r, m]
            for c in range(m):
                acc -= qi[r, c] * y[i + 1, off + c]
            y[i, off + r] = acc


@njit(cache=True, inline="always", error_model="numpy")
def _set_proj(mat, r0, c0, t, scale):
    """``mat[r0:r0+3, c0:c0+3] = 0 + scale * (I - t t^T)`` (:func:`_fill_proj` on zeros)."""
    for r in range(3):
        for c in range(3):
            mat[r0 + r, c0 + c] = 0.0 + scale * ((1.0 if r == c else 0.0) - t[r] * t[c])


@njit(cache=True)
def sweep_workspace(nmax):
    """Scratch of the sweeps for chains of up to ``nmax`` spheres: ``[Q_i | g_i]`` of
    every cell ``(nmax, 6, 7)`` (solved in place), the diagonal block and the lower
    block ``(6, 6)`` each."""
    return np.empty((nmax, 6, 7)), np.empty((6, 6)), np.empty((6, 6))


@njit(cache=True, inline="always", error_model="numpy")
def _rotation_rows(i, n, z, tang, bend, bw, kb_full, kdt, a_w, w_ref, dmat, lo, sol):
    """Rotation rows (scaled by ``1 / w_ref``) of cell ``i`` of the 6x6-block sweeps:
    ``dmat[:3]``, the lower block's ``lo[:3]`` (``[-k P_i | [z_i]x]``, for ``i > 0``) and
    ``sol[:3] = [Up | r]`` (``Up = [-k P_{i+1} | 0]``)."""
    for r in range(3):
        for c in range(6):
            dmat[r, c] = 0.0
            sol[r, c] = 0.0
        dmat[r, r] = a_w / w_ref
    if i > 0:
        _fill_proj(dmat, 0, 0, tang[i], kdt / w_ref)
        _set_proj(lo, 0, 0, tang[i], -kdt / w_ref)
        _fill_cross(lo, 0, 3, z[i], 1.0)
    if i < n - 1:
        _fill_proj(dmat, 0, 0, tang[i + 1], kdt / w_ref)
        _set_proj(sol, 0, 0, tang[i + 1], -kdt / w_ref)
        _fill_cross(dmat, 0, 3, z[i], 1.0)
    for c in range(3):
        sol[c, 6] = (bw[i, c] + kb_full * (bend[i + 1, c] - bend[i, c])) / w_ref


@njit(cache=True, inline="always", error_model="numpy")
def _schur_rows(dmat, sol, lo, qp, r0, p0):
    """``D -= Lo Q_{i-1}``, ``r -= Lo g_{i-1}`` on rows ``r0:r0+3``, over the columns
    ``p0:p0+6`` of ``Lo`` that can be non-zero there (``qp = [Q_{i-1} | g_{i-1}]``); the
    zero diagonal of ``[z_i]x`` in the rotation rows is skipped. Adding a product with an
    exact zero leaves a sum unchanged: the result is that of the dense update bit for bit."""
    for r in range(r0, r0 + 3):
        for c in range(7):
            acc = 0.0
            for p in range(p0, 6):
                if p != r + 3:
                    acc += lo[r, p] * qp[p, c]
            if c < 6:
                dmat[r, c] -= acc
            else:
                sol[r, 6] -= acc


@njit(cache=True, error_model="numpy")
def _sweep_full(n, z, tang, bend, av, bv, bw, kb_full, kdt, a_w, w_ref, sx, h, ws, y):
    """The full 6x6-block sweep (out-of-plane chains) of :func:`fibre_core.flexible.flexible_step`:
    cell ``i = [omega_i, Xs_i]``, rotation rows scaled by ``1 / w_ref``, constraint rows by
    ``1 / h``; block Thomas with a pivoted LU of each diagonal block, solved in place in
    ``qs[i] = [Q_i | g_i]`` (``ws`` from :func:`sweep_workspace`). The lower block's
    constraint rows are the scalar ``sx / (h a_i)`` (zero in the last cell, where the
    update is skipped). :func:`_sweep_tensor` with ``ainv = I / a``, written for the
    scalar coefficients (equal to round-off, ``tests/test_fibre_core.py``)."""
    qs, dmat, lo = ws
    lox = 0.0
    for i in range(n):
        sol = qs[i]
        _rotation_rows(i, n, z, tang, bend, bw, kb_full, kdt, a_w, w_ref, dmat, lo, sol)
        # constraint rows of joint i (scaled by 1 / h)
        if i < n - 1:
            _fill_cross(dmat, 3, 0, z[i], -1.0)
            diag = -(1.0 / av[i] + 1.0 / av[i + 1]) * sx / h
            _fill_cross(sol, 3, 0, z[i + 1], -1.0)
            e = sx / h / av[i + 1]
            lox = sx / h / av[i]
            for r in range(3):
                for c in range(3):
                    dmat[3 + r, 3 + c] = diag if r == c else 0.0
                    sol[3 + r, 3 + c] = e if r == c else 0.0
                sol[3 + r, 6] = -(bv[i, r] / av[i] - bv[i + 1, r] / av[i + 1]) / h
        else:
            _last_constraint_rows(dmat, sol)
        if i > 0:
            qp = qs[i - 1]
            _schur_rows(dmat, sol, lo, qp, 0, 0)
            if i < n - 1:
                for r in range(3, 6):
                    for c in range(6):
                        dmat[r, c] -= lox * qp[r, c]
                    sol[r, 6] -= lox * qp[r, 6]
        _solve_inplace(dmat, sol, 6, 7)
    _block_back(qs, y, n, 6, 0)


@njit(cache=True, inline="always", error_model="numpy")
def _last_constraint_rows(dmat, sol):
    """The last cell has no joint: its ``Xs`` rows are the identity, right-hand side 0."""
    for r in range(3):
        for c in range(7):
            sol[3 + r, c] = 0.0
        for c in range(6):
            dmat[3 + r, c] = 1.0 if c == 3 + r else 0.0


@njit(cache=True, error_model="numpy")
def _sweep_planar(n, z, tang, bend, av, bv, bw, kb, kdt, a_w, w_ref, sx, h, ws, y):
    """Block Thomas on the in-plane unknowns ``[omega_z, Xs_x, Xs_y]`` of each sphere.

    The same rows as the full sweep of :func:`flexible_step` (rotation rows scaled by
    ``1 / w_ref``, constraint rows by ``1 / h``), restricted to indices 2, 3, 4; the
    solution goes to ``y (n, 6)`` in the full layout (zeros out of plane). ``ws`` from
    :func:`sweep_workspace`: the cell's ``[Q_i | g_i]`` is solved in place in
    ``qs[i, :3, :4]``.
    """
    qs, d3, _ = ws
    kw = kdt / w_ref
    for i in range(n):
        s3 = qs[i]
        for r in range(3):
            for c in range(4):
                s3[r, c] = 0.0
            for c in range(3):
                d3[r, c] = 0.0
        d3[0, 0] = a_w / w_ref
        lo00 = lo01 = lo02 = lo_x = 0.0
        if i > 0:
            d3[0, 0] += kw
            lo00, lo01, lo02 = -kw, -z[i, 1], z[i, 0]
        if i < n - 1:
            d3[0, 0] += kw
            s3[0, 0] = -kw
            d3[0, 1], d3[0, 2] = -z[i, 1], z[i, 0]
        s3[0, 3] = (bw[i, 2] + kb * (bend[i + 1, 2] - bend[i, 2])) / w_ref
        if i < n - 1:
            d3[1, 0], d3[2, 0] = -z[i, 1], z[i, 0]
            s3[1, 0], s3[2, 0] = -z[i + 1, 1], z[i + 1, 0]
            diag = -(1.0 / av[i] + 1.0 / av[i + 1]) * sx / h
            d3[1, 1] = d3[2, 2] = diag
            s3[1, 1] = s3[2, 2] = sx / h / av[i + 1]
            if i > 0:
                lo_x = sx / h / av[i]
            for r in range(2):
                s3[1 + r, 3] = -(bv[i, r] / av[i] - bv[i + 1, r] / av[i + 1]) / h
        else:
            d3[1, 1] = d3[2, 2] = 1.0
        if i > 0:
            qp = qs[i - 1]
            for c in range(3):
                d3[0, c] -= lo00 * qp[0, c] + lo01 * qp[1, c] + lo02 * qp[2, c]
                d3[1, c] -= lo_x * qp[1, c]
                d3[2, c] -= lo_x * qp[2, c]
            s3[0, 3] -= lo00 * qp[0, 3] + lo01 * qp[1, 3] + lo02 * qp[2, 3]
            s3[1, 3] -= lo_x * qp[1, 3]
            s3[2, 3] -= lo_x * qp[2, 3]
        _solve_inplace(d3, s3, 3, 4)
    _block_back(qs, y, n, 3, 2)
    for i in range(n):
        y[i, 0] = y[i, 1] = y[i, 5] = 0.0


@njit(cache=True, error_model="numpy")
def _sweep_tensor(n, z, tang, bend, ainv, vfree, bw, kb, kdt, a_w, w_ref, sx, h, ws, y):
    """The full 6x6-block sweep with a sphere coefficient *tensor*: sphere ``i`` moves
    with ``v_i = ainv_i (b_i + X_{i-1} - X_i)`` (``ainv (n, 3, 3)``, ``vfree_i = ainv_i b_i``)
    instead of ``(b_i + X_{i-1} - X_i) / a_i``: the chain pressed on a wall
    (:mod:`fibre_core.contact`). With ``ainv = I / a`` it is :func:`_sweep_full` (tested
    equal). ``ws`` from :func:`sweep_workspace`."""
    qs, dmat, lo = ws
    for i in range(n):
        sol = qs[i]
        _rotation_rows(i, n, z, tang, bend, bw, kb, kdt, a_w, w_ref, dmat, lo, sol)
        # constraint rows of joint i (scaled by 1 / h)
        if i < n - 1:
            _fill_cross(dmat, 3, 0, z[i], -1.0)
            _fill_cross(sol, 3, 0, z[i + 1], -1.0)
            for r in range(3):
                for c in range(3):
                    dmat[3 + r, 3 + c] = -(ainv[i, r, c] + ainv[i + 1, r, c]) * sx / h
                    sol[3 + r, 3 + c] = sx / h * ainv[i + 1, r, c]
                    lo[3 + r, 3 + c] = sx / h * ainv[i, r, c]
                sol[3 + r, 6] = -(vfree[i, r] - vfree[i + 1, r]) / h
        else:
            _last_constraint_rows(dmat, sol)
        if i > 0:
            qp = qs[i - 1]
            _schur_rows(dmat, sol, lo, qp, 0, 0)
            if i < n - 1:  # constraint rows of Lo: [0 | sx / h ainv_i] (zero in the last cell)
                _schur_rows(dmat, sol, lo, qp, 3, 3)
        _solve_inplace(dmat, sol, 6, 7)
    _block_back(qs, y, n, 6, 0)


@njit(cache=True, error_model="numpy")
def _contact_tensors(n, av, bv, act, dist, nrm, ctan, cn, k_c, reach, ainv, vfree):
    """``ainv_i = (a_i I + ct_i (I - n n^T) + cn n n^T)^-1`` (Sherman-Morrison) and
    ``vfree_i = ainv_i (b_i + k (reach - D_i) n)`` of every sphere (inactive: ``I / a_i``)."""
    for i in range(n):
        for r in range(3):
            for c in range(3):
                ainv[i, r, c] = 0.0
        if act[i]:
            al = av[i] + ctan[i]
            beta = cn - ctan[i]
            nv = (nrm[i, 0], nrm[i, 1], 0.0)
            fk = k_c * (reach - dist[i])
            b = (bv[i, 0] + fk * nv[0], bv[i, 1] + fk * nv[1], bv[i, 2])
            sm = beta / (al + beta)
            for r in range(3):
                for c in range(3):
                    ainv[i, r, c] = ((1.0 if r == c else 0.0) - sm * nv[r] * nv[c]) / al
            for r in range(3):
                vfree[i, r] = ainv[i, r, 0] * b[0] + ainv[i, r, 1] * b[1] + ainv[i, r, 2] * b[2]
        else:
            for r in range(3):
                ainv[i, r, r] = 1.0 / av[i]
                vfree[i, r] = bv[i, r] / av[i]
