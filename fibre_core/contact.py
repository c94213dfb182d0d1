"""Sphere-wall contact of fibre chains: channel walls and the contact law.

Geometry
    :class:`Walls`: the two walls ``y = +-y_w(x)`` of a planar channel, ``y_w``
    piecewise linear through ``(x_k, y_k)`` and constant beyond the ends (the
    straight inlet section and the converging walls of the headbox). Walls bound
    ``y`` only; ``z`` is unbounded. :func:`wall_distance` gives the signed distance
    to the nearest point of the polylines (the segment under the point and its two
    neighbours, top and bottom) and the inward normal there (at a corner: along
    the line from the corner to the point).

Contact law (:class:`ContactModel`)
    Non-penetration is a stiff short-range repulsion treated *implicitly* in the
    fibre's own backward-Euler step, plus regularised Coulomb friction. For sphere
    ``i`` at distance ``D`` from its nearest wall (inward normal ``n``) the normal
    force at the end of the step is ``F_n = k (a + delta - D_new)_+ n`` with
    ``D_new = D + dt n . v_new`` (exact for a straight wall), ``a = d/2`` and
    ``delta = tolerance * d``. Linearised in the new velocity it adds
    ``k dt n n^T`` to the sphere's drag-and-inertia coefficient and
    ``k (a + delta - D) n`` to its right-hand side; a normal dashpot ``-c_n n . v``,
    ``c_n = 2 zeta sqrt(k m N)`` (``m`` the sphere mass, ``N`` the fibre's spheres,
    ``zeta = 1``: critical for the whole fibre, a sphere alone is overdamped) stands for
    the lubrication film that keeps a fibre at these Stokes numbers from bouncing (as in
    the spring-dashpot contacts of discrete-element models, Cundall & Strack 1979,
    Geotechnique 29, 47, doi:10.1680/geot.1979.29.1.47). The force is unilateral
    (``F_n > 0``). Everything is solved in
    the same linear system as drag, inertia, bending and the joint constraints
    (6x6 per rigid fibre, block-tridiagonal per flexible chain). The active set
    (spheres with a positive force at the end of the step) is found by an
    active-set iteration on this piecewise-linear problem, which only adds spheres
    within a step (so it ends, and never lets a sphere in; a sphere whose force
    turns slightly adhesive is released at the next step); only fibres within
    reach of a wall take it. Friction opposes the sphere's sliding velocity ``v_t``:
    ``F_t = -mu |F_n| min(1, |v_t|/v_reg) v_t/|v_t|``, linearised as a tangential
    drag ``c_t = mu |F_n| / max(|v_t|, v_reg)`` updated in the same iteration
    (under-relaxed by 1/2, at most ``MAX_CONTACT_ITERATIONS`` solves). A sphere
    that becomes active starts from its ``c_t`` at the end of the previous step (a
    warm start, 0 if it was not pressed): a sliding fibre's friction changes little
    from step to step, so the iteration ends after one or two solves. Measured on
    the four wall reference runs (``tests/golden_kernels.py``): with the warm start
    the velocities after at most 12 solves agree with those after at most 400 to
    1.2e-4; the former cold start (``c_t = 0`` at every step) stopped at 12 solves
    6 % away from its own 400-solve answer. The two converged answers differ by 2 %
    (the active set grows along a different path), which is the resolution of this
    active-set solution, not round-off.

    Why this formulation: a hard complementarity (LCP) constraint is the
    ``k -> inf`` limit of the same step; with ``k`` finite but implicit the step is
    unconditionally stable at the production dt (the stiffness never limits dt),
    there is no tunnelling (the end-of-step gap is what is constrained, whatever
    the approach speed), a fibre squeezed between the flow and a converging wall
    settles at ``D = a + delta - F/k``, and the chain keeps one solve per
    iteration with the existing block structure. Repulsive short-range forces on
    chains of spheres with Coulomb friction are the contact model of Schmid,
    Switzer & Klingenberg (2000, J. Rheol. 44, 781, doi:10.1122/1.551116) and of
    Lindström & Uesaka (2008, J. Chem. Phys. 128, 024901, doi:10.1063/1.2815766);
    here made implicit. A rigid fibre in shear whose end touches the wall then
    "pole-vaults" over its end and leaves farther from the wall (Stover & Cohen
    1990, Rheol. Acta 29, 192, doi:10.1007/BF01331355; Moses, Advani & Reinhardt
    2001, Rheol. Acta 40, 296): tested in ``tests/test_wall_contact.py``.
    Lubrication between sphere and wall and the wall's effect on the drag are not
    modelled (the drag stays the free-stream Morsi-Alexander law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .dual_grid_kernels import interval

#: Coulomb friction coefficient of wet kraft fibres: 0.6-0.8 measured on single wet
#: fibres (Andersson, Nordstrand & Rasmuson 2000, J. Pulp Pap. Sci. 26(2), 67-71);
#: the lower end, for a smooth wall. Carry [0, 0.8] as the uncertainty.
FRICTION_DEFAULT = 0.6
#: Contact stiffness (N/m): a sphere pressed by the drag of a 30 m/s slip (7e-5 N at
#: d = 25 um) goes 7e-8 m = 3e-3 d beyond the contact distance; the implicit step is
#: stable for any k (the coefficient k dt + c_n just adds to the sphere's drag).
STIFFNESS_DEFAULT = 1.0e3
STIFFNESS_RANGE = (1e-3, 1e6)
#: Contact distance delta / d: the repulsion acts within this surface gap; it is also
#: the stated tolerance of non-penetration (a sphere centre never closer than d/2 - delta).
TOLERANCE_DEFAULT = 0.02
TOLERANCE_RANGE = (1e-4, 0.5)
#: Damping ratio zeta of the normal dashpot (1: critical for the whole fibre's mass).
DAMPING_RATIO = 1.0
#: Sliding velocity (m/s) below which friction is viscous (regularised Coulomb law).
SLIP_REGULARISATION = 1e-4
#: Largest number of semi-smooth Newton (active set + friction) solves per fibre-step.
MAX_CONTACT_ITERATIONS = 12


@dataclass(frozen=True)
class ContactModel:
    """Settings of the sphere-wall contact (see the module docstring).

    Parameters
    ----------
    friction : float
        Coulomb coefficient mu >= 0 (``fibres.wall_friction``).
    stiffness : float
        k (N/m) in ``STIFFNESS_RANGE`` (``fibres.contact_stiffness``).
    tolerance : float
        delta / d in ``TOLERANCE_RANGE`` (``fibres.contact_tolerance``).
    slip_regularisation : float
        v_reg (m/s) > 0.
    """

    friction: float = FRICTION_DEFAULT
    stiffness: float = STIFFNESS_DEFAULT
    tolerance: float = TOLERANCE_DEFAULT
    slip_regularisation: float = SLIP_REGULARISATION

    def __post_init__(self):
        checks = (
            ("wall_friction", self.friction, 0.0, 10.0),
            ("contact_stiffness", self.stiffness, *STIFFNESS_RANGE),
            ("contact_tolerance", self.tolerance, *TOLERANCE_RANGE),
            ("slip_regularisation", self.slip_regularisation, 1e-12, 1.0),
        )
        for name, v, lo, hi in checks:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} is out of range, allowed [{lo}, {hi}]")

    def params(self, diameter: float, sphere_mass: float) -> np.ndarray:
        """``[k, a + delta, mu, v_reg, 2 zeta sqrt(k m)]`` for the kernels (SI); the
        kernels scale the last by ``sqrt(N)``."""
        a = 0.5 * diameter
        damp = 2.0 * DAMPING_RATIO * math.sqrt(self.stiffness * sphere_mass)
        return np.array(
            [
                self.stiffness,
                a + self.tolerance * diameter,
                self.friction,
                self.slip_regularisation,
                damp,
            ]
        )


@dataclass(frozen=True)
class Walls:
    """The walls ``y = +-y_w(x)`` of a planar channel (see the module docstring).

    Parameters
    ----------
    x : (m,) array_like
        Increasing abscissae (m), m >= 2.
    half_height : (m,) array_like
        ``y_w`` there (m), > 0. The segments must be longer than the reach of a contact
        (a few sphere diameters), true of any mesh's node columns.
    """

    x: tuple
    half_height: tuple

    def __post_init__(self):
        x = np.asarray(self.x, dtype=float)
        y = np.asarray(self.half_height, dtype=float)
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise ValueError("walls need matching 1D arrays x and half_height of length >= 2")
        if not (np.isfinite(x).all() and np.isfinite(y).all() and (y > 0).all()):
            raise ValueError("wall half heights must be positive and finite")
        if np.any(np.diff(x) <= 0):
            raise ValueError("wall abscissae must increase")

    @classmethod
    def from_heights(cls, x, height) -> Walls:
        x = np.asarray(x, dtype=float)
        return cls(tuple(x), tuple(0.5 * np.asarray(height, dtype=float)))

    def arrays(self) -> np.ndarray:
        """``(2, m)``: x and y_w, the form the kernels take."""
        return np.ascontiguousarray(np.array([self.x, self.half_height], dtype=float))

    def gap(self, points: np.ndarray):
        """Signed distance ``(n,)`` (m, > 0 inside) of ``points (n, 3)`` to the nearest
        wall and the inward unit normal ``(n, 3)`` of that wall."""
        pts = np.ascontiguousarray(points, dtype=float)
        dist = np.empty(pts.shape[0])
        normal = np.zeros((pts.shape[0], 3))
        _gap_kernel(pts, self.arrays(), dist, normal)
        return dist, normal


NO_WALLS = np.zeros((2, 0))
NO_CONTACT = np.zeros(5)


def fit_inside(walls: Walls, centres, directions, nseg, diameter: float, clearance: float):
    """Centres moved towards the axis (``y -> 0``) just as far as needed for every sphere
    of the straight fibre to keep ``D >= d/2 + clearance`` from the walls.

    ``centres (nf, 3)`` m, ``directions (nf, 3)`` unit, ``nseg (nf,)``; the fibre is
    ``centre + s p``, ``s = (i - (N - 1)/2) d``. Centres that fit are returned unchanged;
    a fibre that fits nowhere on its vertical raises ``ValueError``.
    """
    c = np.array(centres, dtype=float)
    p = np.asarray(directions, dtype=float)
    nseg = np.asarray(nseg)
    nmax = int(nseg.max())
    i = np.arange(nmax)[None, :]
    s = np.where(i < nseg[:, None], (i - 0.5 * (nseg[:, None] - 1)) * diameter, 0.0)
    need = 0.5 * diameter + clearance

    def fits(y):
        pts = c[:, None, :] + s[..., None] * p[:, None, :]
        pts[..., 1] += (y - c[:, 1])[:, None]
        gap = walls.gap(pts.reshape(-1, 3))[0].reshape(pts.shape[:2])
        return gap.min(axis=1) >= need

    ok = fits(c[:, 1])
    if ok.all():
        return c
    lo, hi = np.zeros(c.shape[0]), c[:, 1].copy()
    if not fits(lo)[~ok].all():
        raise ValueError("a fibre does not fit between the walls at its release angle")
    for _ in range(60):  # bisection to ~1e-18 of the height
        mid = 0.5 * (lo + hi)
        f = fits(mid)
        lo = np.where(f, mid, lo)
        hi = np.where(f, hi, mid)
    c[~ok, 1] = lo[~ok]
    return c


@njit(cache=True, inline="always", error_model="numpy")
def _segment_offset(x0, y0, x1, y1, x, y):
    """Offset ``(rx, ry)`` of (x, y) from its nearest point on the segment (x0, y0)-(x1, y1)."""
    dx = x1 - x0
    dy = y1 - y0
    t = ((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy)
    t = min(max(t, 0.0), 1.0)
    return x - (x0 + t * dx), y - (y0 + t * dy)


@njit(cache=True, inline="always", error_model="numpy")
def _candidate(wx, wy, k, last, x, y):
    """Offset ``(rx, ry)`` of (x, y) from its nearest point on segment ``k`` of the top
    wall polyline; ``k = -1`` and ``k = last + 1``: the flat continuations beyond the ends."""
    if k < 0 or k > last:
        # nearest point of the half-line y = wy[end] beyond that end
        rx = x - (min(x, wx[0]) if k < 0 else max(x, wx[last + 1]))
        ry = y - (wy[0] if k < 0 else wy[last + 1])
        return rx, ry
    return _segment_offset(wx[k], wy[k], wx[k + 1], wy[k + 1], x, y)


@njit(cache=True, inline="always", error_model="numpy")
def _polyline_distance(wx, wy, m, last, x, y, inside):
    """Signed distance (> 0 when ``inside``) of (x, y) to the top wall polyline near
    segment ``m`` and the inward unit normal (the unit vector from the nearest point to
    (x, y); on the wall, the segment's lower normal). The three candidates (segments
    ``m - 1, m, m + 1``) are compared by squared distance, in that order, the first of
    equal ones kept; one square root and one normalisation for the nearest.

    A neighbour is skipped when it surely loses: every point of segment ``m + 1`` lies
    at ``x >= wx[m + 1]``, so its squared distance is at least ``(wx[m + 1] - x)^2``;
    when that exceeds segment ``m``'s (with margins far above round-off: 1e-10 of the
    coordinate in x, 1e-12 relative in the square) the comparison cannot pick it.
    Likewise ``m - 1`` with ``x - wx[m]``. The same result as comparing all three, two
    divisions fewer for a sphere away from the segment's ends."""
    rxm, rym = _candidate(wx, wy, m, last, x, y)
    r2m = rxm * rxm + rym * rym
    tol = 1e-10 * abs(x) + 1e-300
    lim = r2m * (1.0 + 1e-12)
    best, bx, by, bk = r2m, rxm, rym, m
    gap = x - wx[m] - tol  # m <= last always: wx[m] is a vertex
    if not (gap > 0.0 and gap * gap > lim):
        rx, ry = _candidate(wx, wy, m - 1, last, x, y)
        r2 = rx * rx + ry * ry
        if not (r2m < r2):  # segment m wins only if strictly nearer (it came second)
            best, bx, by, bk = r2, rx, ry, m - 1
    gap = wx[m + 1] - x - tol
    if not (gap > 0.0 and gap * gap > lim):
        rx, ry = _candidate(wx, wy, m + 1, last, x, y)
        r2 = rx * rx + ry * ry
        if r2 < best:
            best, bx, by, bk = r2, rx, ry, m + 1
    dist = math.sqrt(best)
    if dist > 0.0:
        bx /= dist
        by /= dist
    elif 0 <= bk <= last:  # on the wall: the segment's lower normal
        dx = wx[bk + 1] - wx[bk]
        dy = wy[bk + 1] - wy[bk]
        inv = 1.0 / math.sqrt(dx * dx + dy * dy)
        bx, by = dy * inv, -dx * inv
    else:
        bx, by = 0.0, -1.0
    if not inside:
        return -dist, -bx, -by
    return dist, bx, by


@njit(cache=True, error_model="numpy")
def wall_distance(walls, x, y, guess):
    """Distance ``D`` (m, > 0 inside) of (x, y) to the nearest wall, the inward unit
    normal ``(nx, ny)`` there and the segment index (the next ``guess``).

    The distance to the polyline of the wall on the point's side (the segment under the
    point and its two neighbours); beyond the ends the walls continue flat (``y_w`` constant).
    Inside means ``|y| < y_w(x)``. ``walls (2, m)``. A caller's first ``guess`` is an
    ``np.int64``, not a literal ``0``: numba would compile a second, literal-typed copy
    of this function (and :func:`~fibre_core.dual_grid_kernels.interval`) for it.
    """
    wx = walls[0]
    wy = walls[1]
    m = interval(wx, x, guess)
    last = wx.shape[0] - 2
    xc = min(max(x, wx[0]), wx[last + 1])
    yw = wy[m] + (xc - wx[m]) * (wy[m + 1] - wy[m]) / (wx[m + 1] - wx[m])
    # the channel is symmetric: for y >= 0 every point of the top wall is at least as
    # near as its mirror image on the bottom wall, so only the wall on the point's side
    # is measured (the same value as the smaller of the two)
    if y >= 0.0:
        top, tnx, tny = _polyline_distance(wx, wy, m, last, x, y, y <= yw)
        return top, tnx, tny, m
    bot, bnx, bny = _polyline_distance(wx, wy, m, last, x, -y, -y <= yw)
    return bot, bnx, -bny, m


@njit(cache=True, error_model="numpy")
def surely_clear(walls, pos, f, n, vel, dt, reach):
    """Whether no sphere of chain ``f`` (``n`` spheres, ``pos (nf, n_max, 3)`` m, end-of-step
    velocities ``vel (n_max, 3)`` m/s) can be within ``reach`` (m) of a wall in this step
    of ``dt`` (s): ``D_i + dt min(v_i . n_i, 0) >= reach`` for every sphere, ``D_i`` the
    :func:`wall_distance`. A conservative exact filter, no :func:`wall_distance` call.

    With ``need = reach + dt max_i |v_i,xy|``, take the window ``x in [x_min - need,
    x_max + need]`` of the chain's spheres and ``y_low``, the smallest wall height
    ``wy`` at the vertices of the segments meeting it (the flat continuations beyond the
    ends included: the end vertices). A wall point in the window is at least ``y_low -
    |y_i|`` from sphere ``i`` (its height is at least ``y_low``; the channel is symmetric,
    the nearer wall is the one on the sphere's side), one outside at least ``need``
    (horizontally). So when ``y_low - max_i |y_i| >= need`` every sphere is inside, at
    least ``need`` from every wall point, and :func:`wall_distance`, the distance to
    part of the wall polyline, only larger: ``D_i - dt |v_i . n_i| >= reach``. A margin
    of 1e-9 ``reach`` covers round-off: the decision of the per-sphere test is unchanged
    whenever this returns True.
    """
    wx = walls[0]
    wy = walls[1]
    x_lo = x_hi = pos[f, 0, 0]
    y_abs = 0.0
    v2 = 0.0
    for i in range(n):
        x_lo = min(x_lo, pos[f, i, 0])
        x_hi = max(x_hi, pos[f, i, 0])
        y_abs = max(y_abs, abs(pos[f, i, 1]))
        v2 = max(v2, vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
    need = (reach + dt * math.sqrt(v2)) * (1.0 + 1e-9)
    lo = interval(wx, x_lo - need, -1)
    hi = interval(wx, x_hi + need, lo)
    y_low = wy[lo]
    for k in range(lo + 1, hi + 2):
        y_low = min(y_low, wy[k])
    return y_low - y_abs >= need


@njit(cache=True, error_model="numpy")
def _gap_kernel(points, walls, dist, normal):
    g = np.int64(0)  # not a literal 0 (see wall_distance)
    for k in range(points.shape[0]):
        dist[k], normal[k, 0], normal[k, 1], g = wall_distance(walls, points[k, 0], points[k, 1], g)
        normal[k, 2] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def friction_coefficient(fn, vx, vy, vz, nx, ny, mu, v_reg):
    """Tangential drag ``c_t = mu F_n / max(|v_t|, v_reg)`` (kg/s) of a sphere pressed
    with ``F_n`` (N) on a wall of normal ``n`` while moving at ``v``."""
    vn = vx * nx + vy * ny
    tx = vx - vn * nx
    ty = vy - vn * ny
    vt = math.sqrt(tx * tx + ty * ty + vz * vz)
    return mu * fn / max(vt, v_reg)


@njit(cache=True, inline="always", error_model="numpy")
def relaxed_friction(ct_old, fn, vx, vy, vz, nx, ny, mu, v_reg):
    """One under-relaxed fixed-point update of a sphere's friction coefficient within the
    implicit contact iterations (:func:`friction_coefficient` at the normal force ``fn``,
    clipped at 0, averaged with the previous value once there is one).

    Returns the new coefficient (kg/s) and whether it moved by more than 1e-3 of itself.
    """
    ct_new = friction_coefficient(max(fn, 0.0), vx, vy, vz, nx, ny, mu, v_reg)
    if ct_old > 0.0:
        ct_new = 0.5 * (ct_new + ct_old)
    return ct_new, abs(ct_new - ct_old) > 1e-3 * ct_new + 1e-300
