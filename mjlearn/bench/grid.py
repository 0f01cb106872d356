"""Cells per minute of a small comparison grid and of a 40-cell study (with the study's overhead beyond
its cells): one local worker, two, and Ray on the same CPUs."""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from mjlearn.experiments.compare import cells, compare
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import GridOptions
from mjlearn.experiments.study import Axis, StudyConfig, run_study
from mjlearn.experiments.study import cells as study_cells


def _short_runs(quick: bool) -> RunConfig:
    """The base of the benchmark's grids: short flights on little data (shorter still when quick)."""
    return RunConfig(
        video=False,
        seconds=0.1 if quick else 0.5,
        explore_episodes=2 if quick else 5,
        explore_steps=20 if quick else 100,
        model_options=(("epochs", 3 if quick else 50),),
        planner_options=(("samples", 20), ("horizon", 3)) if quick else (),
    )


def small_grid(quick: bool) -> CompareConfig:
    """2 robots x (2 models + the oracle) x 2 seeds of short flights (shorter still when quick)."""
    return CompareConfig(
        robots=("crazyflie", "ionocraft"),
        models=("lstsq", "mlp"),
        planners=("random",),
        seeds=2,
        base=_short_runs(quick),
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


def overhead_study(quick: bool) -> StudyConfig:
    """A 40-cell study of short real cells, robot x model x noise x 5 seeds (4 tiny cells when quick)."""
    return StudyConfig(
        axes=(
            Axis("robot", ("crazyflie", "ionocraft")),
            Axis("model", ("lstsq", "mlp")),
            Axis("noise", (0.0, 0.01) if not quick else (0.0,)),
        ),
        seeds=1 if quick else 5,
        base=_short_runs(quick),
    )


def study_overhead(quick: bool = False) -> dict:
    """Cells/minute of a 40-cell study through local with 1 and 2 workers and Ray with 2 CPUs, and its
    overhead: the share of the workers' wall time not spent inside a cell (process start, imports,
    checking every cell, the last cells' tail, writing results, figures and the page). Quick: one worker."""
    study = overhead_study(quick)
    n = len(study_cells(study))
    workers = min(2, os.cpu_count() or 1)
    backends = {"local_1": (GridOptions(workers=1, progress=False), 1)}
    if not quick:
        backends[f"local_{workers}"] = (GridOptions(workers=workers, progress=False), workers)
        try:
            import ray  # noqa: F401

            backends[f"ray_{workers}"] = (
                GridOptions(backend="ray", workers=workers, progress=False),
                workers,
            )
        except ImportError:
            pass
    results: dict = {"cells": n, "load_average_before": os.getloadavg()[0]}  # others' work slows cells
    for name, (options, used) in backends.items():
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            run_study(study, Path(folder), options)
            seconds = time.perf_counter() - start
            timing = json.loads((Path(folder) / "results.json").read_text())["timing"]
        inside = timing["cells_wall_s"]
        results[name] = {
            "seconds": seconds,
            "cells_per_min": 60.0 * n / seconds,
            "cells_s": inside,
            "overhead": 1.0 - inside / (used * seconds),
        }
    results["load_average_after"] = os.getloadavg()[0]
    return results
