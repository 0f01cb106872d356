"""Studies: a grid over any fields of the run config, over seeds, on the grid engine.

`StudyConfig` (`study_config`) says what varies; `run_study` runs every cell through
`mjlearn.experiments.grid` (local processes or Ray, resumable) and writes the outputs (`study_outputs`).
"""

from __future__ import annotations

import time
from pathlib import Path

from mjlearn.core.fileio import check_output_dir, make_dir, remove_output
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.grid import GridOptions, resume_plan, run_grid
from mjlearn.experiments.lockstep import lockstep_batches, run_in_lockstep
from mjlearn.experiments.run import run_experiment
from mjlearn.experiments.study_config import (
    Axis,
    StudyCell,
    StudyConfig,
    axis_fields,
    cells,
    parse_axis,
    parse_value,
)
from mjlearn.experiments.study_outputs import RESULTS_FILE, write_outputs
from mjlearn.experiments.study_table import records


def run_cell(config: RunConfig, folder: Path) -> dict:
    """A study cell: the full stack, quietly."""
    return run_experiment(config, folder)


def run_study(
    study: StudyConfig,
    out_dir: Path,
    options: GridOptions = GridOptions(),
    command: str | None = None,
    log=None,
    extra_figures: dict | None = None,
    grid: list[StudyCell] | None = None,
) -> list[dict]:
    """Run every cell and write the study's outputs into out_dir (see `study_outputs`; `extra_figures`:
    file name -> plot(path, rows)); return the summary rows, one per combination.

    Every cell is checked before anything is written. With `options.resume`, `log` (a callable taking a
    line) hears how many cells are reused and how many rerun; results.json records it under "resume".
    `grid`: the study's cells, when the caller has them already (`cells(study)`).
    """
    out_dir = Path(out_dir)
    grid = cells(study) if grid is None else grid
    check_output_dir(out_dir / "cells")
    make_dir(out_dir)
    remove_output(out_dir / RESULTS_FILE)  # the folder is complete again when this study has finished
    plan = resume_plan([c.cell for c in grid], out_dir / "cells") if options.resume else None
    if plan is not None and log is not None:
        log(plan.line())
    started = time.perf_counter()
    batches = (lockstep_batches, run_in_lockstep)  # cells that allow it fly their evaluation together
    results = run_grid([c.cell for c in grid], run_cell, out_dir / "cells", options, batches)
    timing = {"grid_s": time.perf_counter() - started}
    resume = None if plan is None else {k: len(getattr(plan, k)) for k in ("reused", "rerun", "missing")}
    rows, failed = write_outputs(
        out_dir, study, records(grid, results), command, timing, resume, extra_figures
    )
    for name, reason in failed.items():
        if log is not None:
            log(f"{name} not written: {reason}")
    return rows


__all__ = [
    "Axis",
    "StudyCell",
    "StudyConfig",
    "axis_fields",
    "cells",
    "parse_axis",
    "parse_value",
    "run_cell",
    "run_study",
]
