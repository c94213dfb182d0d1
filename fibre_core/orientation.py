"""Orientation statistics: in-plane angle, FOPD, Gaussian fit, anisotropy.

The orientation angle ``alpha`` (deg) of a fibre is the angle of its end-to-end
vector in the x-y plane from the streamwise x axis, folded into (-90, 90]
(a fibre has no head or tail). The fibre orientation probability distribution
(FOPD) ``Psi(alpha)`` is a pdf over degrees (it integrates to 1 over (-90, 90]).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit


def in_plane_angle(vectors: np.ndarray) -> np.ndarray:
    """Angle (deg) in (-90, 90] of ``vectors (..., 3)`` from the x axis in the x-y plane."""
    v = np.asarray(vectors, dtype=float)
    a = np.degrees(np.arctan2(v[..., 1], v[..., 0]))
    a = np.where(a > 90.0, a - 180.0, a)
    a = np.where(a <= -90.0, a + 180.0, a)
    return a


def fopd(alpha_deg: np.ndarray, bins: int = 18) -> tuple[np.ndarray, np.ndarray]:
    """Histogram pdf of ``alpha_deg`` over (-90, 90] deg.

    Returns
    -------
    centres : (bins,) array, deg
    pdf : (bins,) array, 1/deg; ``sum(pdf) * (180 / bins) == 1``.
    """
    a = np.asarray(alpha_deg, dtype=float)
    if a.size == 0:
        raise ValueError("no fibre angles to build a FOPD from")
    edges = np.linspace(-90.0, 90.0, bins + 1)
    counts, _ = np.histogram(a, bins=edges)
    width = 180.0 / bins
    return 0.5 * (edges[:-1] + edges[1:]), counts / (a.size * width)


def gaussian_offset(alpha, amplitude, mean, sigma, offset):
    """``amplitude * exp(-(alpha - mean)^2 / (2 sigma^2)) + offset``."""
    return amplitude * np.exp(-0.5 * ((alpha - mean) / sigma) ** 2) + offset


@dataclass(frozen=True)
class GaussianFit:
    amplitude: float
    mean_deg: float
    sigma_deg: float
    offset: float

    def __call__(self, alpha_deg):
        return gaussian_offset(
            alpha_deg, self.amplitude, self.mean_deg, self.sigma_deg, self.offset
        )

    @property
    def anisotropy(self) -> float:
        """``Psi(0) / Psi(90 deg)`` of the fit."""
        return float(self(0.0) / self(90.0))

    def as_dict(self) -> dict:
        return {
            "amplitude": self.amplitude,
            "mean_deg": self.mean_deg,
            "sigma_deg": self.sigma_deg,
            "offset": self.offset,
        }


def fit_gaussian(centres: np.ndarray, pdf: np.ndarray) -> GaussianFit:
    """Three-parameter Gaussian plus offset fitted to a FOPD (scipy ``curve_fit``).

    The mean is free; the offset is bounded to be non-negative so that
    ``Psi(90)`` stays a density.
    """
    c = np.asarray(centres, dtype=float)
    p = np.asarray(pdf, dtype=float)
    base = float(p.min())
    p0 = [max(float(p.max()) - base, 1e-6), 0.0, 30.0, base]
    bounds = ([0.0, -90.0, 0.5, 0.0], [np.inf, 90.0, 1e3, np.inf])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        popt, _ = curve_fit(gaussian_offset, c, p, p0=p0, bounds=bounds, maxfev=20000)
    return GaussianFit(*[float(v) for v in popt])


def histogram_anisotropy(centres: np.ndarray, pdf: np.ndarray) -> float:
    """``Psi(0) / Psi(90)`` from the histogram: the bins at 0 over the mean of the end bins.

    With an even number of bins the two bins either side of 0 are averaged.
    Returns ``inf`` when no fibre lies in the end bins.
    """
    c = np.asarray(centres)
    p = np.asarray(pdf)
    order = np.argsort(np.abs(c))
    near0 = p[order[:2]].mean() if c.size % 2 == 0 else p[order[0]]
    ends = 0.5 * (p[0] + p[-1])
    return float(near0 / ends) if ends > 0 else float("inf")


def order_parameter(alpha_deg: np.ndarray) -> float:
    """``<cos 2 alpha>``: 0 for an isotropic in-plane population, 1 when all lie along x."""
    return float(np.cos(2.0 * np.radians(np.asarray(alpha_deg, dtype=float))).mean())


def bootstrap_intervals(
    alpha_deg: np.ndarray, bins: int = 18, n_boot: int = 200, seed: int = 0, level: float = 0.95
) -> dict:
    """Percentile bootstrap intervals (resampling fibres) of the FOPD statistics.

    Returns ``{"anisotropy_fit": (lo, hi), "anisotropy_histogram": (lo, hi),
    "order_parameter": (lo, hi)}``; with a couple of hundred fibres the tails of the
    FOPD, and so ``Psi(0)/Psi(90)``, rest on a handful of fibres.
    """
    a = np.asarray(alpha_deg, dtype=float)
    rng = np.random.default_rng(seed)
    fit_a, hist_a, order = [], [], []
    for _ in range(n_boot):  # resampling loop: statistics, not the time step
        sample = a[rng.integers(0, a.size, a.size)]
        c, pdf = fopd(sample, bins)
        try:
            fit_a.append(fit_gaussian(c, pdf).anisotropy)
        except RuntimeError:
            fit_a.append(np.nan)
        hist_a.append(histogram_anisotropy(c, pdf))
        order.append(order_parameter(sample))
    q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]

    def interval(v):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return [float(x) for x in np.percentile(v, q)] if v.size else [float("nan")] * 2

    return {
        "anisotropy_fit": interval(fit_a),
        "anisotropy_histogram": interval(hist_a),
        "order_parameter": interval(order),
        "level": level,
        "n_boot": n_boot,
    }
