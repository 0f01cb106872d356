"""Repeat-and-median timing shared by every benchmark."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def measure(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> dict:
    """Seconds per call of `fn`: median, min, max and relative spread over `repeats` after `warmup`."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    times = np.asarray(times)
    median = float(np.median(times))
    return {
        "median_s": median,
        "min_s": float(times.min()),
        "max_s": float(times.max()),
        "spread": float((times.max() - times.min()) / median) if median > 0 else 0.0,
        "repeats": repeats,
    }
