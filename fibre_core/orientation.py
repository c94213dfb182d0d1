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
from scipy import stats
from scipy.optimize import OptimizeWarning, curve_fit

from .gaussian_fit import LOWER, UPPER, fit_gaussian_batch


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
    a = np.asarray(alpha_deg, dtype=float).ravel()
    if a.size == 0:
        raise ValueError("no fibre angles to build a FOPD from")
    edges = np.linspace(-90.0, 90.0, bins + 1)
    return 0.5 * (edges[:-1] + edges[1:]), fopd_rows(a[None, :], bins)[0]


def fopd_rows(alpha_deg: np.ndarray, bins: int = 18) -> np.ndarray:
    """:func:`fopd`'s pdf of every row of ``alpha_deg (B, n)`` (deg), ``(B, bins)`` 1/deg.

    The bins of ``np.histogram`` over ``bins + 1`` equal edges on [-90, 90] (half-open, the
    last one closed at 90 deg; angles outside are not counted), row by row.
    """
    a = np.atleast_2d(np.asarray(alpha_deg, dtype=float))
    edges = np.linspace(-90.0, 90.0, bins + 1)
    k = np.searchsorted(edges, a, side="right") - 1
    k[a == edges[-1]] = bins - 1
    inside = (k >= 0) & (k < bins)
    rows = np.broadcast_to(np.arange(a.shape[0])[:, None], a.shape)
    counts = np.bincount((rows * bins + k)[inside], minlength=a.shape[0] * bins).reshape(
        a.shape[0], bins
    )
    return counts / (a.shape[1] * (180.0 / bins))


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


def _start(pdf: np.ndarray, start: GaussianFit | None) -> list[float]:
    base = float(pdf.min())
    if start is None:
        return [max(float(pdf.max()) - base, 1e-6), 0.0, 30.0, base]
    return [max(start.amplitude, 1e-9), start.mean_deg, max(start.sigma_deg, 0.6), start.offset]


def _curve_fit(centres, pdf, p0) -> np.ndarray:
    """scipy's ``curve_fit`` (trust-region reflective) of one FOPD; RuntimeError if it fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        popt, _ = curve_fit(
            gaussian_offset, centres, pdf, p0=p0, bounds=(LOWER, UPPER), maxfev=20000
        )
    return popt


#: Below this Psi(0)/Psi(90) (a nearly flat FOPD, where the Gaussian is barely determined
#: and its least-squares cost has several local minima) the batch's local iteration is not
#: trusted and ``curve_fit`` fits the row, as before the batch. Measured on resamples of
#: mixtures of a Gaussian and a uniform FOPD (300 fibres): below ~2 the batch ended in a
#: minimum of higher cost than ``curve_fit``'s in up to 10 % of the resamples; from 2.3 up
#: in none of 2,200, nor in the ten populations of ``make run`` (anisotropy 8-62).
BATCH_MIN_ANISOTROPY = 3.0


def _anisotropy(x: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return gaussian_offset(0.0, *x.T) / gaussian_offset(90.0, *x.T)


def fit_gaussian_rows(centres: np.ndarray, pdf: np.ndarray, start: GaussianFit | None = None):
    """:func:`fit_gaussian` of every row of ``pdf (B, nb)``: parameters ``(B, 4)``
    (amplitude, mean, sigma, offset; ``nan`` where the fit fails).

    All rows are solved together (:func:`fibre_core.gaussian_fit.fit_gaussian_batch`). A
    row is fitted by scipy's ``curve_fit`` from the same start instead where the batch has
    not converged (a flat valley: e.g. all fibres in one bin, where a narrower, higher
    Gaussian fits as well), or where the start's or the row's fit has Psi(0)/Psi(90) below
    ``BATCH_MIN_ANISOTROPY`` (a nearly flat FOPD, with several local minima).
    """
    c = np.asarray(centres, dtype=float)
    p = np.atleast_2d(np.asarray(pdf, dtype=float))
    if start is None:
        p0 = np.array([_start(row, None) for row in p])
    else:
        p0 = np.array(_start(p[0], start))
    if start is not None and not start.anisotropy >= BATCH_MIN_ANISOTROPY:
        x, ok = np.full((p.shape[0], 4), np.nan), np.zeros(p.shape[0], bool)
    else:
        x, ok = fit_gaussian_batch(c, p, p0)
        ok &= _anisotropy(x) >= BATCH_MIN_ANISOTROPY
    for b in np.flatnonzero(~ok):
        row_p0 = p0 if p0.ndim == 1 else p0[b]
        try:
            x[b] = _curve_fit(c, p[b], row_p0)
        except RuntimeError:
            x[b] = np.nan
    return x


def fit_gaussian(centres: np.ndarray, pdf: np.ndarray, start: GaussianFit | None = None):
    """Three-parameter Gaussian plus offset fitted to a FOPD (least squares).

    The mean is free; the offset is bounded to be non-negative so that
    ``Psi(90)`` stays a density. ``start``: an initial guess (e.g. the full sample's
    fit when fitting bootstrap resamples). Solved to round-off by
    :func:`fit_gaussian_rows`; RuntimeError if no fit is found.
    """
    x = fit_gaussian_rows(centres, np.asarray(pdf, dtype=float)[None, :], start)[0]
    if not np.isfinite(x).all():
        raise RuntimeError("the Gaussian fit of the FOPD did not converge")
    return GaussianFit(*[float(v) for v in x])


def histogram_anisotropy(centres: np.ndarray, pdf: np.ndarray) -> float:
    """``Psi(0) / Psi(90)`` from the histogram: the bins at 0 over the mean of the end bins.

    With an even number of bins the two bins either side of 0 are averaged.
    Returns ``inf`` when no fibre lies in the end bins.
    """
    return float(histogram_anisotropy_rows(centres, np.asarray(pdf)[None, :])[0])


def histogram_anisotropy_rows(centres: np.ndarray, pdf: np.ndarray) -> np.ndarray:
    """:func:`histogram_anisotropy` of every row of ``pdf (B, bins)``, ``(B,)``."""
    c = np.asarray(centres)
    p = np.asarray(pdf, dtype=float)
    order = np.argsort(np.abs(c))
    near0 = p[:, order[:2]].mean(axis=1) if c.size % 2 == 0 else p[:, order[0]]
    ends = 0.5 * (p[:, 0] + p[:, -1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ends > 0, near0 / np.where(ends > 0, ends, 1.0), np.inf)


def order_parameter(alpha_deg: np.ndarray) -> float:
    """``<cos 2 alpha>``: 0 for an isotropic in-plane population, 1 when all lie along x."""
    return float(np.cos(2.0 * np.radians(np.asarray(alpha_deg, dtype=float))).mean())


#: Bootstrap resamples (the fit statistic, a least-squares fit per resample, gets
#: N_BOOT_FIT): the Monte Carlo error of a 95 % limit, about sqrt(0.025 * 0.975 / n)
#: in probability (0.35 % and 0.5 %), is well below the sampling error of the fibres.
N_BOOT = 2000
N_BOOT_FIT = 1000


def _interval(sample_stat, a: np.ndarray, n_boot: int, rng, level: float, vectorized: bool):
    """BCa interval of ``sample_stat`` over fibres, and how many resamples left it undefined.

    An undefined value (``nan``: a fit that fails; ``inf``: a ratio over an empty bin)
    is kept as ``+inf`` (the ratio is unbounded there), so it moves the upper limit
    instead of being dropped. BCa needs finite jackknife values and bootstrap
    distribution; if either is not finite, the percentile interval of the full
    distribution is returned (``method: percentile``).
    """
    res = stats.bootstrap(
        (a,),
        sample_stat,
        n_resamples=n_boot,
        vectorized=vectorized,
        confidence_level=level,
        method="BCa",
        rng=rng,
    )
    dist = np.asarray(res.bootstrap_distribution, dtype=float)
    undefined = int(np.count_nonzero(~np.isfinite(dist)))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    method = "BCa"
    if undefined or not (np.isfinite(lo) and np.isfinite(hi)):
        d = np.where(np.isfinite(dist), dist, np.inf)
        q = (1 - level) / 2
        lo = float(np.quantile(d, q, method="lower"))
        hi = float(np.quantile(d, 1 - q, method="higher"))
        method = "percentile"
    return [lo, hi], undefined, method


def bootstrap_intervals(
    alpha_deg: np.ndarray,
    bins: int = 18,
    n_boot: int = N_BOOT,
    seed: int = 0,
    level: float = 0.95,
) -> dict:
    """Bootstrap intervals (resampling fibres) of the FOPD statistics, BCa (Efron 1987).

    ``scipy.stats.bootstrap`` with ``n_boot`` resamples (at most ``N_BOOT_FIT`` for the
    fit) of the fibres' outlet angles
    ``alpha_deg (n,)`` (deg). Returns ``{"anisotropy_fit": [lo, hi],
    "anisotropy_histogram": [lo, hi], "order_parameter": [lo, hi], "n_undefined":
    {statistic: resamples}, "method": {statistic: "BCa" | "percentile"}, "level",
    "n_boot": {statistic: resamples}}``. An anisotropy is undefined in a resample
    where the fit fails or no fibre falls in the end bins; those resamples are counted
    in ``n_undefined`` and taken as unbounded (docs/physics.md, Sect. 2.2). With a
    couple of hundred fibres the tails of the FOPD, and so ``Psi(0)/Psi(90)``, rest
    on a handful of fibres.
    """
    a = np.asarray(alpha_deg, dtype=float)
    if a.size < 2:
        nan = [float("nan")] * 2
        return {
            "anisotropy_fit": nan,
            "anisotropy_histogram": nan,
            "order_parameter": nan,
            "n_undefined": {},
            "method": {},
            "level": level,
            "n_boot": 0,
        }
    rng = np.random.default_rng(seed)
    try:
        start = fit_gaussian(*fopd(a, bins))
    except RuntimeError:
        start = None

    centres = fopd(a, bins)[0]

    def rowwise(stat):
        # scipy passes resamples (B, n) or, for BCa's estimate, the sample (n,)
        def fn(sample, axis=-1):
            assert axis in (-1, np.ndim(sample) - 1)  # the resampled fibres are the last axis
            rows = np.asarray(sample, dtype=float).reshape(-1, sample.shape[-1])
            return stat(fopd_rows(rows, bins)).reshape(sample.shape[:-1])

        return fn

    def fit_anisotropy(pdf):
        # the fit depends on the bin counts only: the n jackknife samples of BCa give
        # at most `bins` distinct histograms, each fitted once
        uniq, inverse = np.unique(pdf, axis=0, return_inverse=True)
        return _anisotropy(fit_gaussian_rows(centres, uniq, start=start))[inverse.ravel()]

    def hist_anisotropy(pdf):
        return histogram_anisotropy_rows(centres, pdf)

    def order(sample, axis=-1):
        return np.cos(2.0 * np.radians(sample)).mean(axis=axis)

    out = {"n_undefined": {}, "method": {}, "level": level, "n_boot": n_boot}
    out["n_boot"] = {"order_parameter": n_boot, "anisotropy_histogram": n_boot}
    out["n_boot"]["anisotropy_fit"] = min(n_boot, N_BOOT_FIT)
    for name, fn, vec in (
        ("order_parameter", order, True),
        ("anisotropy_histogram", rowwise(hist_anisotropy), True),
        ("anisotropy_fit", rowwise(fit_anisotropy), True),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # degenerate jackknife: handled in _interval
            out[name], out["n_undefined"][name], out["method"][name] = _interval(
                fn, a, out["n_boot"][name], rng, level, vec
            )
    return out
