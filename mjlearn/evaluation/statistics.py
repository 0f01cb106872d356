"""Summaries over seeds: a success rate's confidence interval, the quartiles of a metric, and a paired
bootstrap of the difference between two methods flown on the same seeds (docs/protocol.md).

Ten seeds are few: 9/10 successes is compatible with a true rate anywhere from 0.60 to 0.98, and the
Wilson score interval says so honestly where the normal approximation would claim up to 1.09. A seed
whose metric is NaN or infinite failed, whatever else it reports: it counts in n and as a failure,
never dropped, so a method that diverges on 3 of 10 seeds never reads as good as one that does not.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from mjlearn.errors import ConfigError

Z_95 = 1.959963984540054  # standard normal quantile for a two-sided 95 % interval
BOOTSTRAP_RESAMPLES = 10_000  # an interval end then moves by under 1 % of its width between bootstrap seeds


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


def finite(value) -> bool:
    """Whether a metric is a number that is neither NaN nor infinite (None: not measured, not finite)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def quartiles(values: Iterable[float | None]) -> dict:
    """Median, first and third quartile and count of the finite values (None for each when none)."""
    kept = np.asarray([v for v in values if finite(v)], dtype=float)
    if kept.size == 0:
        return {"median": None, "q1": None, "q3": None, "n": 0}
    q1, median, q3 = np.percentile(kept, [25, 50, 75])
    return {"median": float(median), "q1": float(q1), "q3": float(q3), "n": int(kept.size)}


def success_summary(successes: Sequence[bool]) -> dict:
    """n, successes, success rate and its 95 % Wilson interval over seeds (rate None when n is 0)."""
    n, won = len(successes), sum(bool(s) for s in successes)
    low, high = wilson_interval(won, n)
    return {"n": n, "success": won, "success_rate": won / n if n else None, "success_ci95": [low, high]}


def paired_bootstrap(
    a: Mapping[int, float], b: Mapping[int, float], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> dict:
    """The mean over seeds of a[seed] - b[seed] with a 95 % percentile-bootstrap interval (seeds drawn
    with replacement `resamples` times from numpy's generator seeded `seed`, so the interval repeats).

    "A beats B" may be claimed when the interval excludes zero (`excludes_zero`). Raises ConfigError
    unless both map the same seeds (two or more) to finite values: a failed seed has no RMS, so compare
    success (1/0) or give failures a stated penalty value, never drop them."""
    if set(a) != set(b):
        raise ConfigError(f"a paired interval needs the same seeds, got {sorted(a)} and {sorted(b)}")
    seeds = sorted(a)
    if len(seeds) < 2:
        raise ConfigError(f"a bootstrap interval needs at least 2 paired seeds, got {len(seeds)}")
    bad = [s for s in seeds if not (finite(a[s]) and finite(b[s]))]
    if bad:
        raise ConfigError(f"seeds {bad} have a non-finite value: count failures explicitly, never drop them")
    if not isinstance(resamples, int) or resamples < 100:
        raise ConfigError(f"resamples must be a whole number >= 100, got {resamples!r}")
    differences = np.array([a[s] - b[s] for s in seeds], dtype=float)
    draws = np.random.default_rng(seed).integers(0, len(seeds), size=(resamples, len(seeds)))
    low, high = np.percentile(differences[draws].mean(axis=1), [2.5, 97.5])
    return {
        "n": len(seeds),
        "difference": float(differences.mean()),
        "ci95": [float(low), float(high)],
        "excludes_zero": bool(low > 0 or high < 0),
        "resamples": resamples,
        "seed": seed,
    }
