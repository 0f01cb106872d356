"""Summaries over seeds: a success rate's confidence interval and the quartiles of a metric.

Ten seeds are few: 9/10 successes is compatible with a true rate anywhere from 0.60 to 0.98, and the
Wilson score interval says so honestly where the normal approximation would claim up to 1.09.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

Z_95 = 1.959963984540054  # standard normal quantile for a two-sided 95 % interval


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (0, 1 for no trials)."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, not 1 - 1e-16
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def quartiles(values: Iterable[float | None]) -> dict:
    """Median, first and third quartile and count of the finite values (None for each when none)."""
    finite = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if finite.size == 0:
        return {"median": None, "q1": None, "q3": None, "n": 0}
    q1, median, q3 = np.percentile(finite, [25, 50, 75])
    return {"median": float(median), "q1": float(q1), "q3": float(q3), "n": int(finite.size)}
