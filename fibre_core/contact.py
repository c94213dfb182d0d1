"""Sphere-wall contact of fibre chains: the contact law (the channel walls and the
distance to them: :mod:`fibre_core.walls`).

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
    active-set iteration on this piecewise-linear problem: a sphere joins it when its
    force would be positive, and leaves it again when the solve holding it came out
    adhesive (it was pulled onto the wall), for the first ``RELEASE_ITERATIONS``
    solves; after them the set only grows, so the iteration ends (a sphere left
    slightly adhesive then is free at the next step). Only fibres within reach of a
    wall take it. Letting adhesive spheres go matters: a chain landing tilted, or
    bent, can be pushed at some spheres and pulled at their neighbours, and the
    friction of the pushed ones, far above mu times the chain's real load, held it
    (a landed chain slid at 0.97 of the Coulomb bound u_t - mu u_n, and in the paper
    field a 1 mm flexible fibre released at the wall was held at its downstream end
    until it folded double and stalled: ``tests/test_wall_contact.py``).

    Friction opposes the sphere's sliding velocity ``v_t``:
    ``F_t = -mu |F_n| min(1, |v_t|/v_reg) v_t/|v_t|``, linearised as a tangential
    drag ``c_t = mu |F_n| / max(|v_t|, v_reg)`` updated in the same iteration
    (under-relaxed by 1/2, at most ``MAX_CONTACT_ITERATIONS`` solves). A sphere
    that becomes active starts from its ``c_t`` at the end of the previous step (a
    warm start, 0 if it was not pressed): a sliding fibre's friction changes little
    from step to step, so the iteration ends after one or two solves. Measured on
    the four wall reference runs (``tests/golden_kernels.py``): the velocities after
    at most 12 solves agree with those after at most 400 (releases allowed in all
    but the last 8) to 3e-5 of the largest velocity; allowing releases in only the
    first 8 of 400 solves gives the same answer (to 3e-10): the active set settles
    within them. Before adhesive spheres were let go, the 12- and 400-solve answers
    agreed to 1.2e-4 but differed from today's by 0.2-2 %: the set grew along a path
    that kept pulled spheres in it.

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
#: Solves within which a sphere whose contact force came out adhesive leaves the active set
#: again; after them the set only grows (so the iteration ends).
RELEASE_ITERATIONS = 8
#: Bits of the kernels' per-fibre contact flag of a step: pressed on a wall; the active set
#: still changing after ``MAX_CONTACT_ITERATIONS`` solves; the set settled but a sphere's
#: friction coefficient still moving by more than 1e-3 of itself.
PRESSED, SET_UNSETTLED, FRICTION_UNSETTLED = 1, 2, 4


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


NO_CONTACT = np.zeros(5)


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
