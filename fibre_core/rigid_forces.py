"""Sums over the spheres of a rigid chain: the forces of its 6x6 system (numba).

Split from :func:`fibre_core.kernels.rigid_step` so that the sphere loop, the hot loop of
every rigid population, runs as straight-line code the compiler vectorises across
spheres (AVX2: four at a time): the particle Reynolds numbers first, then the drag
coefficients (the Stokes limit needs no table lookup), then the sums. Compiled with
``fastmath={"reassoc", "contract"}``: the sums may be reordered (partial sums per SIMD
lane) and multiply-adds fused. Nothing else of fast-math (no finite-math or
reciprocal approximations). The results differ from strict left-to-right summation by
round-off (``tests/test_kernel_golden.py``).
"""

from __future__ import annotations

import math

from numba import njit

from .drag import MORSI_ALEXANDER, drag_factor

#: Particle Reynolds number below which Morsi & Alexander's factor is exactly 1 (Stokes).
RE_STOKES = float(MORSI_ALEXANDER[0, 0])


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
def _slip_reynolds(u, o, n, d, nu, v0x, v0y, v0z, wpx, wpy, wpz, re):
    """``re[i] = |u_i - v_i| d / nu`` of sphere ``i`` at ``s_i = (i - (n-1)/2) d`` moving
    with ``v_i = V + s_i (W x p)``."""
    for i in range(n):
        s = (i - 0.5 * (n - 1)) * d
        ex = u[o + i, 0] - (v0x + s * wpx)
        ey = u[o + i, 1] - (v0y + s * wpy)
        ez = u[o + i, 2] - (v0z + s * wpz)
        re[i] = math.sqrt(ex * ex + ey * ey + ez * ez) * d / nu


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
def _sums(u, grad, o, n, d, m_dt, v0x, v0y, v0z, px, py, pz, wpx, wpy, wpz, cd):
    """The sums of the rigid system over the spheres, drag coefficients ``cd (n,)``
    (kg/s): ``(A, S1, S2, F (3), G (3), 2 Omega-sum (3))`` with ``a_i = m/dt + cd_i``,
    ``A = sum a_i``, ``S1 = sum a_i s_i``, ``S2 = sum a_i s_i^2``, ``q_i = m/dt v_i +
    cd_i u_i``, ``F = sum q_i``, ``G = sum s_i p x q_i``, and the sum of the
    vorticity halves ``curl(u) / 2`` at the spheres."""
    a_sum = s1 = s2 = 0.0
    fx = fy = fz = gx = gy = gz = ox = oy = oz = 0.0
    for i in range(n):
        s = (i - 0.5 * (n - 1)) * d
        vx = v0x + s * wpx
        vy = v0y + s * wpy
        vz = v0z + s * wpz
        ux = u[o + i, 0]
        uy = u[o + i, 1]
        uz = u[o + i, 2]
        c = cd[i]
        a = m_dt + c
        a_sum += a
        s1 += a * s
        s2 += a * s * s
        qx = m_dt * vx + c * ux
        qy = m_dt * vy + c * uy
        qz = m_dt * vz + c * uz
        fx += qx
        fy += qy
        fz += qz
        gx += s * (py * qz - pz * qy)
        gy += s * (pz * qx - px * qz)
        gz += s * (px * qy - py * qx)
        ox += 0.5 * (grad[o + i, 2, 1] - grad[o + i, 1, 2])
        oy += 0.5 * (grad[o + i, 0, 2] - grad[o + i, 2, 0])
        oz += 0.5 * (grad[o + i, 1, 0] - grad[o + i, 0, 1])
    return a_sum, s1, s2, fx, fy, fz, gx, gy, gz, ox, oy, oz


@njit(cache=True, error_model="numpy")
def sphere_sums(u, grad, o, n, d, nu, c_t, m_dt, v0, p, wp, re, cd):
    """Drag coefficients and the sums of :func:`_sums` for the spheres ``o .. o + n`` of
    the flat flow arrays ``u (., 3)`` (m/s), ``grad (., 3, 3)`` (1/s) of a rigid chain
    with centre velocity ``v0``, direction ``p`` and ``wp = W x p`` (tuples); ``re``,
    ``cd (>= n,)`` scratch. Drag: ``3 pi mu d f(Re)`` (``c_t f``), Morsi & Alexander's
    ``f`` (:func:`fibre_core.drag.drag_factor`), 1 below ``RE_STOKES``."""
    _slip_reynolds(u, o, n, d, nu, v0[0], v0[1], v0[2], wp[0], wp[1], wp[2], re)
    stokes = True
    for i in range(n):
        if re[i] >= RE_STOKES:
            stokes = False
            break
    for i in range(n):
        cd[i] = c_t if stokes else c_t * drag_factor(re[i])
    return _sums(u, grad, o, n, d, m_dt, v0[0], v0[1], v0[2], p[0], p[1], p[2], wp[0], wp[1],
                 wp[2], cd)  # fmt: skip
