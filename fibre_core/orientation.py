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
