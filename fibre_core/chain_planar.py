"""Block LDL^T sweeps of a planar chain (numba): the exactly split in-plane half
``omega_z, (Xs_x, Xs_y)`` of the system of :mod:`fibre_core.chain_ldl` (its conventions,
scalings and rows; 1x1 rotation pivots, 2x2 joint pivots, no pivoting: the system is
quasi-definite), for a chain in a plane ``z = const`` in a flow without ``z`` components.

``ldl_planar``: the free chain (scalar sphere mobilities ``1 / a_i``);
``ldl_planar_tensor``: the chain pressed on a wall, whose spheres move with the mobility
*tensors* of :func:`fibre_core.chain_sweeps._contact_tensors`. The walls of a 2D field
are lines in the plane, so every contact normal ``n`` and sliding direction ``s`` lies in
the plane and each tensor is its in-plane 2x2 block plus ``zz`` (no ``xz``, ``yz``
entries: exactly zero); with no out-of-plane force the 6x6-block system splits into
this half and a half with a zero right-hand side, as for the free chain.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy")
def _ldl2(n, z, bend, bw, kb, kdt, a_w, w_ref, sx, h, av, bv, ainv, vfree, fac, y):
    """Block LDL^T of the planar chain's in-plane system and the solve (see the module
    docstring): the sphere mobilities ``1 / av[i]`` (``ainv`` is ``None``: the free
    chain) or the in-plane blocks of ``ainv[i] (3, 3)``, with ``vfree[i] = ainv_i b_i``.
    ``fac`` holds the factors (12 a cell; ``fac[i, 8:12]`` the multiplier ``H E`` on
    ``Xs_{i+1}``, row-major: ``e H`` for the free chain); the solution goes to ``y (n,
    6)`` in the full layout (zeros out of plane)."""
    al = a_w / w_ref
    k = kdt / w_ref
    sh = sx / h
    ih = 1.0 / h
    s = al + k if n > 1 else al
    kx0, kx1 = -z[0, 1], z[0, 0]
    s00 = s11 = 1.0
    s01 = rx0 = rx1 = 0.0
    if ainv is None:  # (numba prunes a branch on ``is None`` alone, not in a compound test)
        if n > 1:
            s00 = s11 = -(1.0 / av[0] + 1.0 / av[1]) * sh
            rx0 = -(bv[0, 0] / av[0] - bv[1, 0] / av[1]) / h
            rx1 = -(bv[0, 1] / av[0] - bv[1, 1] / av[1]) / h
    elif n > 1:
        s00 = -(ainv[0, 0, 0] + ainv[1, 0, 0]) * sh
        s01 = -(ainv[0, 0, 1] + ainv[1, 0, 1]) * sh
        s11 = -(ainv[0, 1, 1] + ainv[1, 1, 1]) * sh
        rx0 = -(vfree[0, 0] - vfree[1, 0]) * ih
        rx1 = -(vfree[0, 1] - vfree[1, 1]) * ih
    rn = m0 = m1 = gx0 = gx1 = 0.0
    for i in range(n):
        rot = (bw[i, 2] + kb * (bend[i + 1, 2] - bend[i, 2])) / w_ref
        r = rot if i == 0 else rn + rot
        if i > 0:
            r = r - m0 * gx0 - m1 * gx1  # the Schur update of the elimination of Xs_{i-1}
        g = 1.0 / s
        gw = g * r
        fac[i, 0] = gw
        if i == n - 1:
            break
        l0, l1 = g * kx0, g * kx1
        lww = -k * g
        fac[i, 1], fac[i, 2], fac[i, 3] = l0, l1, lww
        s00 -= kx0 * l0
        s01 -= kx0 * l1
        s11 -= kx1 * l1
        rx0 -= kx0 * gw
        rx1 -= kx1 * gw
        zp0, zp1 = -z[i + 1, 1], z[i + 1, 0]
        m0, m1 = zp0 - kx0 * lww, zp1 - kx1 * lww
        sn = al + k + (k if i + 1 < n - 1 else 0.0) + k * lww
        rn = k * gw
        inv = 1.0 / (s00 * s11 - s01 * s01)
        h00, h01, h11 = s11 * inv, -s01 * inv, s00 * inv
        gx0, gx1 = h00 * rx0 + h01 * rx1, h01 * rx0 + h11 * rx1
        lx0, lx1 = h00 * m0 + h01 * m1, h01 * m0 + h11 * m1
        j = i + 1
        if ainv is None:  # E = e I
            e = sh / av[j]
            q00, q01, q10, q11 = e * h00, e * h01, e * h01, e * h11
        else:  # E = sh C_{i+1}, symmetric; H E general
            e00, e01, e11 = sh * ainv[j, 0, 0], sh * ainv[j, 0, 1], sh * ainv[j, 1, 1]
            q00, q01 = h00 * e00 + h01 * e01, h00 * e01 + h01 * e11
            q10, q11 = h01 * e00 + h11 * e01, h01 * e01 + h11 * e11
        fac[i, 4], fac[i, 5], fac[i, 6], fac[i, 7] = gx0, gx1, lx0, lx1
        fac[i, 8], fac[i, 9], fac[i, 10], fac[i, 11] = q00, q01, q10, q11
        s = sn - m0 * lx0 - m1 * lx1
        if i + 1 == n - 1:
            continue
        if ainv is None:
            kx0, kx1 = zp0 - e * lx0, zp1 - e * lx1
            c1 = -(1.0 / av[j] + 1.0 / av[j + 1]) * sh
            ee = e * e
            s00, s01, s11 = c1 - ee * h00, -ee * h01, c1 - ee * h11
            rx0 = -(bv[j, 0] / av[j] - bv[j + 1, 0] / av[j + 1]) / h - e * gx0
            rx1 = -(bv[j, 1] / av[j] - bv[j + 1, 1] / av[j + 1]) / h - e * gx1
        else:
            kx0 = zp0 - (e00 * lx0 + e01 * lx1)
            kx1 = zp1 - (e01 * lx0 + e11 * lx1)
            # the next joint pivot, with its Schur update E^T H E = E (H E)
            s00 = -(ainv[j, 0, 0] + ainv[j + 1, 0, 0]) * sh - (e00 * q00 + e01 * q10)
            s01 = -(ainv[j, 0, 1] + ainv[j + 1, 0, 1]) * sh - (e00 * q01 + e01 * q11)
            s11 = -(ainv[j, 1, 1] + ainv[j + 1, 1, 1]) * sh - (e01 * q01 + e11 * q11)
            rx0 = -(vfree[j, 0] - vfree[j + 1, 0]) * ih - (e00 * gx0 + e01 * gx1)
            rx1 = -(vfree[j, 1] - vfree[j + 1, 1]) * ih - (e01 * gx0 + e11 * gx1)
    w = fac[n - 1, 0]
    x0 = x1 = 0.0
    y[n - 1, 2] = w
    y[n - 1, 3] = y[n - 1, 4] = 0.0
    for i in range(n - 2, -1, -1):
        x0, x1 = (fac[i, 4] - fac[i, 6] * w - fac[i, 8] * x0 - fac[i, 9] * x1,
                  fac[i, 5] - fac[i, 7] * w - fac[i, 10] * x0 - fac[i, 11] * x1)  # fmt: skip
        w = fac[i, 0] - fac[i, 1] * x0 - fac[i, 2] * x1 - fac[i, 3] * w
        y[i, 2], y[i, 3], y[i, 4] = w, x0, x1
    for i in range(n):
        y[i, 0] = y[i, 1] = y[i, 5] = 0.0


@njit(cache=True, error_model="numpy")
def ldl_planar(n, z, tang, bend, av, bv, bw, kb, kdt, a_w, w_ref, sx, h, fac, y):
    """Block LDL^T on the in-plane unknowns ``omega_z, (Xs_x, Xs_y)`` of a free planar
    chain: the in-plane half of :func:`fibre_core.chain_ldl.ldl_full` (same scalings;
    ``P_zz = 1`` in the plane), 1x1 omega pivots, 2x2 Xs pivots. Sphere coefficients
    ``av (n,)`` kg/s, ``bv (n, 3)`` N, ``bw (n, 3)`` N m (``tang`` unread: in the plane
    ``P_zz = 1``); ``fac`` from :func:`fibre_core.chain_ldl.ldl_workspace`. Flops per
    cell: ~75 (factor and forward), 18 (back-substitution)."""
    _ldl2(n, z, bend, bw, kb, kdt, a_w, w_ref, sx, h, av, bv, None, None, fac, y)


@njit(cache=True, error_model="numpy")
def ldl_planar_tensor(n, z, tang, bend, ainv, vfree, bw, kb, kdt, a_w, w_ref, sx, h, fac, y):
    """:func:`ldl_planar` with sphere mobility tensors: sphere ``i`` moves with ``v_i =
    ainv_i (b_i + X_{i-1} - X_i)`` (``ainv (n, 3, 3)``, of which the in-plane block is
    read; ``vfree_i = ainv_i b_i``), the planar chain pressed on a wall. It is
    :func:`fibre_core.chain_ldl.ldl_tensor` of such a chain, to round-off (tested), at
    ~100 flops per cell instead of ~700."""
    # av, bv unread with a tensor: placeholders of their types (numba prunes only ``None``)
    _ldl2(n, z, bend, bw, kb, kdt, a_w, w_ref, sx, h, vfree[0], vfree, ainv, vfree, fac, y)
