"""Cells per minute of a small comparison grid and of a 40-cell study (with the study's overhead beyond
its tasks, a task being a cell alone or a lockstep batch of cells): one local worker, two, and Ray on
the same CPUs."""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from mjlearn.experiments.compare import cells, compare
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import CELL_FILE, Cell, GridOptions
from mjlearn.experiments.lockstep import lockstep_batches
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


LOCKSTEP = "auto"  # the study default: both backends batch the same cells (stacked fits, lockstep flights)


def study_overhead(quick: bool = False) -> dict:
    """Cells/minute of a 40-cell study through local with 1 and 2 workers and Ray with 2 CPUs, all at
    `--lockstep auto`, Ray's over the local workers' (`ray_vs_local`), and each one's overhead: the share
    of the workers' wall time not spent inside a task (a cell alone or a lockstep batch of cells), i.e.
    process start, imports, checking every cell, the last tasks' tail, writing results, figures and the
    page. Quick: one worker."""
    study = overhead_study(quick)
    grid = [c.cell for c in study_cells(study)]
    workers = min(2, os.cpu_count() or 1)
    backends = {"local_1": GridOptions(workers=1, progress=False, lockstep=LOCKSTEP)}
    if not quick:
        backends[f"local_{workers}"] = GridOptions(workers=workers, progress=False, lockstep=LOCKSTEP)
        try:
            import ray  # noqa: F401

            backends[f"ray_{workers}"] = GridOptions(
                backend="ray", workers=workers, progress=False, lockstep=LOCKSTEP
            )
        except ImportError:
            pass
    results: dict = {
        "cells": len(grid),
        "lockstep": LOCKSTEP,
        "load_average_before": os.getloadavg()[0],  # others' work slows cells
    }
    for name, options in backends.items():
        results[name] = _study_through(study, grid, options)
    if f"ray_{workers}" in results:
        ray, local = results[f"ray_{workers}"], results[f"local_{workers}"]
        results["ray_vs_local"] = ray["cells_per_min"] / local["cells_per_min"]
    results["load_average_after"] = os.getloadavg()[0]
    return results


def _study_through(study: StudyConfig, grid: list[Cell], options: GridOptions) -> dict:
    """One run of the study through `options`: its wall time, cells/minute, the cells' own wall time
    (`cells_s`: a batched cell's runs from its own start to its batch's end, so a batch's cells overlap),
    the tasks' (`tasks_s`) and the overhead outside the tasks."""
    tasks = grid_tasks(grid, options)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        run_study(study, Path(folder), options)
        seconds = time.perf_counter() - start
        timing = json.loads((Path(folder) / "results.json").read_text())["timing"]
        inside = tasks_seconds(tasks, Path(folder) / "cells")
    return {
        "seconds": seconds,
        "cells_per_min": 60.0 * len(grid) / seconds,
        "tasks": len(tasks),
        "cells_s": timing["cells_wall_s"],
        "tasks_s": inside,
        "overhead": 1.0 - inside / (options.workers * seconds),
    }


def grid_tasks(grid: list[Cell], options: GridOptions) -> list[list[Cell]]:
    """The tasks a study's grid runs as (mjlearn.experiments.grid.run_grid): with `--lockstep auto`, the
    lockstep batches for its workers, each other cell alone; with `off`, every cell alone."""
    if options.lockstep == "off":
        return [[cell] for cell in grid]
    return lockstep_batches(grid, options.workers or os.cpu_count() or 1)


def tasks_seconds(tasks: list[list[Cell]], cells_dir: Path) -> float:
    """The summed wall time of the tasks run into `cells_dir`, each from its first cell's cell.json
    (written as the task starts) to the newest file of its cells (metrics.json, written last; a failed
    cell's last output). Read off the files, as a batch's time is nowhere recorded whole."""
    total = 0.0
    for task in tasks:
        folders = [cells_dir / cell.name for cell in task]
        start = min((folder / CELL_FILE).stat().st_mtime for folder in folders)
        end = max(path.stat().st_mtime for folder in folders for path in folder.rglob("*"))
        total += end - start
    return total
