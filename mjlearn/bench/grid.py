"""Cells per minute of a small comparison grid: one local worker, two, and Ray on the same CPUs."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from mjlearn.experiments.compare import cells, compare
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import GridOptions


def small_grid(quick: bool) -> CompareConfig:
    """2 robots x (2 models + the oracle) x 2 seeds of short flights (shorter still when quick)."""
    return CompareConfig(
        robots=("crazyflie", "ionocraft"),
        models=("lstsq", "mlp"),
        planners=("random",),
        seeds=2,
        base=RunConfig(
            video=False,
            seconds=0.1 if quick else 0.5,
            explore_episodes=2 if quick else 5,
            explore_steps=20 if quick else 100,
            model_options=(("epochs", 3 if quick else 50),),
            planner_options=(("samples", 20), ("horizon", 3)) if quick else (),
        ),
    )


def grid_cells_per_min(quick: bool = False) -> dict:
    """Cells/minute through local with 1 and 2 workers and Ray with 2 CPUs, measured in one run."""
    config = small_grid(quick)
    n = len(cells(config))
    workers = min(2, os.cpu_count() or 1)
    backends = {
        "local_1": GridOptions(workers=1, progress=False),
        f"local_{workers}": GridOptions(workers=workers, progress=False),
    }
    try:
        import ray  # noqa: F401

        backends[f"ray_{workers}"] = GridOptions(backend="ray", workers=workers, progress=False)
    except ImportError:
        pass
    results: dict = {"cells": n}
    for name, options in backends.items():
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            compare(config, Path(folder), options)
            seconds = time.perf_counter() - start
        results[name] = {"seconds": seconds, "cells_per_min": 60.0 * n / seconds}
    results["speedup_local"] = (
        results[f"local_{workers}"]["cells_per_min"] / results["local_1"]["cells_per_min"]
    )
    return results
