"""Sphere drag after Morsi & Alexander (1972), doi:10.1017/S0022112072001806.

``C_D = a1 + a2/Re + a3/Re**2`` with piecewise constants over the particle
Reynolds number ``Re = |u - v| d / nu``. The drag force on a sphere is written
as a Stokes drag times a correction factor::

    F = 3 pi mu d f(Re) (u - v),   f(Re) = C_D Re / 24 = (a1 Re + a2 + a3/Re) / 24

so that ``f -> 1`` in the Stokes limit (Re < 0.1, a2 = 24).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Upper Re bound of each range and its (a1, a2, a3). Beyond 5e4 the last range is used.
MORSI_ALEXANDER = np.array(
    [
        # Re_upper, a1, a2, a3
        [0.1, 0.0, 24.0, 0.0],
        [1.0, 3.690, 22.73, 0.0903],
        [10.0, 1.222, 29.1667, -3.8889],
        [100.0, 0.6167, 46.50, -116.67],
        [1000.0, 0.3644, 98.33, -2778.0],
        [5000.0, 0.357, 148.62, -4.75e4],
        [10000.0, 0.46, -490.546, 57.87e4],
        [50000.0, 0.5191, -1662.5, 5.4167e6],
    ]
)


@njit(cache=True, error_model="numpy")
def drag_factor(re: float) -> float:
    """``f = C_D Re / 24`` (dimensionless, 1 in Stokes flow) at particle Reynolds number ``re``."""
    table = MORSI_ALEXANDER
    if re < table[0, 0]:
        return 1.0
    k = table.shape[0] - 1
    for i in range(table.shape[0]):
        if re < table[i, 0]:
            k = i
            break
    a1 = table[k, 1]
    a2 = table[k, 2]
    a3 = table[k, 3]
    return (a1 * re + a2 + a3 / re) / 24.0


def drag_coefficient(re: np.ndarray) -> np.ndarray:
    """C_D(Re) from the table, vectorised (for plots and tests)."""
    re = np.asarray(re, dtype=float)
    out = np.empty_like(re)
    for idx, r in np.ndenumerate(re):
        out[idx] = 24.0 * drag_factor(float(r)) / r
    return out
