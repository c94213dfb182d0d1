"""The FOPD's Gaussian-plus-offset fit for many histograms at once (bootstrap resamples).

The same least-squares problem as :func:`fibre_core.orientation.fit_gaussian` (scipy's
``curve_fit``, trust-region reflective): minimise ``sum_k (A exp(-(a_k - m)^2 / (2 s^2))
+ c - p_k)^2`` over ``x = (A, m, s, c)`` with ``A >= 0``, ``-90 <= m <= 90``,
``0.5 <= s <= 1000``, ``c >= 0``, one row per histogram. Here every row is solved by a
projected Levenberg-Marquardt iteration (Marquardt 1963, doi:10.1137/0111030) with the
analytic Jacobian, all rows in one array operation per iteration, run until a step no
longer changes the parameters beyond round-off, or no step lowers the cost: a tighter
optimum than ``curve_fit``'s (``xtol = ftol = 1e-8``), reached in 1/10-1/35 of its time
for a few hundred resamples. A row that does not converge within ``MAX_ITERATIONS`` is
reported (``ok`` False) for the caller to fit one by one. The iteration is local: on a
nearly flat FOPD (Psi(0)/Psi(90) of about 2 or less) it ends in another local minimum than
``curve_fit`` in up to 10 % of the resamples, so the caller keeps ``curve_fit`` there
(:data:`fibre_core.orientation.BATCH_MIN_ANISOTROPY`).
"""

from __future__ import annotations

import numpy as np

#: Bounds of (amplitude, mean deg, sigma deg, offset), as in ``fit_gaussian``.
LOWER = np.array([0.0, -90.0, 0.5, 0.0])
UPPER = np.array([np.inf, 90.0, 1e3, np.inf])
#: Iterations before a row is declared not converged.
MAX_ITERATIONS = 400
#: A step is converged when no parameter moves by more than this, relative.
STEP_TOLERANCE = 1e-12


def _model(x: np.ndarray, centres: np.ndarray):
    """Model values ``(B, nb)``, the exponentials ``(B, nb)`` and ``u = (a - m) / s``."""
    u = (centres[None, :] - x[:, 1:2]) / x[:, 2:3]
    e = np.exp(-0.5 * u * u)
    return x[:, 0:1] * e + x[:, 3:4], e, u


def _cost(x, centres, pdf):
    f, _, _ = _model(x, centres)
    r = f - pdf
    return 0.5 * np.einsum("bk,bk->b", r, r)


def fit_gaussian_batch(centres: np.ndarray, pdf: np.ndarray, start: np.ndarray):
    """Fit ``pdf (B, nb)`` (1/deg) at ``centres (nb,)`` (deg) from ``start (4,)`` or ``(B, 4)``.

    Returns ``x (B, 4)`` (amplitude 1/deg, mean deg, sigma deg, offset 1/deg) and
    ``ok (B,)``: the row converged (a step of Marquardt's iteration changed no parameter
    by more than ``STEP_TOLERANCE`` relative to its size, or to a floor where the parameter
    is near 0, or no step could lower the cost) to a finite cost.
    """
    c = np.asarray(centres, dtype=float)
    p = np.atleast_2d(np.asarray(pdf, dtype=float))
    nrow = p.shape[0]
    x = np.clip(np.broadcast_to(np.asarray(start, float), (nrow, 4)).copy(), LOWER, UPPER)
    lam = np.full(nrow, 1e-3)
    done = np.zeros(nrow, bool)
    cost = _cost(x, c, p)
    eye = np.eye(4)
    # the size below which a parameter counts as 0 in the step test (the mean can be ~0
    # deg, the offset 0 1/deg): 1e-9 deg, and 1e-12 of the histogram's peak
    peak = np.max(np.abs(p), axis=1, initial=0.0)[:, None]
    floor = np.concatenate([1e-12 * peak, np.full((nrow, 2), 1e-9), 1e-12 * peak], axis=1)
    floor = np.maximum(floor, 1e-300)
    for _ in range(MAX_ITERATIONS):
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        xa, pa = x[act], p[act]
        f, e, u = _model(xa, c)
        r = f - pa
        amp, sig = xa[:, 0:1], xa[:, 2:3]
        # d r / d (A, m, s, c), (b, nb, 4)
        jac = np.stack([e, amp * e * u / sig, amp * e * u * u / sig, np.ones_like(e)], axis=-1)
        g = np.einsum("bki,bk->bi", jac, r)
        h = np.einsum("bki,bkj->bij", jac, jac)
        # a parameter on its bound with the gradient pushing outwards stays there
        fixed = ((xa <= LOWER) & (g > 0)) | ((xa >= UPPER) & (g < 0))
        free = ~fixed
        diag = np.einsum("bii->bi", h)
        damp = h + (lam[act, None] * np.where(diag > 0, diag, 1.0))[:, :, None] * eye
        mask = free[:, :, None] & free[:, None, :]
        sys_ = np.where(mask, damp, eye)
        rhs = np.where(free, -g, 0.0)
        step = np.linalg.solve(sys_, rhs[..., None])[..., 0]
        trial = np.clip(xa + step, LOWER, UPPER)
        new_cost = _cost(trial, c, pa)
        better = new_cost < cost[act]
        tiny = np.abs(trial - xa) <= STEP_TOLERANCE * np.maximum(np.abs(xa), floor[act])
        still = tiny.all(axis=1)
        acc = act[better]
        x[acc] = trial[better]
        cost[acc] = new_cost[better]
        lam[acc] = np.maximum(lam[acc] / 3.0, 1e-12)
        rej = act[~better]
        lam[rej] *= 4.0
        # converged: the step no longer moves the parameters, or no step lowers the cost
        done[act[still]] = True
        done[rej[lam[rej] > 1e16]] = True
    return x, done & np.isfinite(cost)
