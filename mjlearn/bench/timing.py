"""Repeat-and-median timing shared by every benchmark."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def measure(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> dict:
    """Seconds per call of `fn`: median, min, max and relative spread over `repeats` after `warmup`,
    and the median CPU time of the calling thread (`median_cpu_s`: what the call needs of a core,
    which load from other processes inflates less than wall time; threads it starts are not counted)."""
    for _ in range(warmup):
        fn()
    times, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.thread_time()
        fn()
        times.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
    times = np.asarray(times)
    median = float(np.median(times))
    return {
        "median_s": median,
        "min_s": float(times.min()),
        "max_s": float(times.max()),
        "spread": float((times.max() - times.min()) / median) if median > 0 else 0.0,
        "median_cpu_s": float(np.median(cpu)),
        "repeats": repeats,
    }
