"""Comparisons: robots x models x planners (x controllers) x seeds, the oracle always included: a preset
of `study`.

The same cells, engine and outputs as `mjlearn study` over the axes robot, model (with the oracle),
planner and, when more than MPC is compared, controller, plus `compare.png` (success and position RMS
per model and planner, one column per robot).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mjlearn.evaluation.experiment_plots import plot_comparison
from mjlearn.experiments.config import CompareConfig, options_for_model
from mjlearn.experiments.grid import Cell, GridOptions
from mjlearn.experiments.study import Axis, StudyConfig, run_study
from mjlearn.experiments.study import cells as study_cells
from mjlearn.experiments.study_outputs import OUTPUTS as STUDY_OUTPUTS
from mjlearn.mpc.dynamics import ORACLE

OUTPUTS = (*STUDY_OUTPUTS, "compare.png")  # results.json first removed, then written last


def study_of(config: CompareConfig, seeds: tuple[int, ...] | None = None) -> StudyConfig:
    """The study a comparison is: robot x model (the oracle added) x planner, over `seeds` (None:
    config.seeds seeds from config.base.seed; the CLI passes the protocol's report seeds by default)."""
    models = config.models if ORACLE in config.models else (*config.models, ORACLE)
    options = config.all_model_options
    base = dataclasses.replace(
        config.base,
        task=config.task,
        model_options=tuple(options_for_model(config.base.model, dict(options)).items()),
        policy_options=(),
    )
    axes = [Axis("robot", config.robots), Axis("model", models), Axis("planner", config.planners)]
    if config.controllers != ("mpc",):
        axes.append(Axis("controller", config.controllers))
    return StudyConfig(
        axes=tuple(axes),
        seeds=config.seeds if seeds is None else seeds,
        base=base,
        model_options=options,
        policy_options=config.policy_options,
    )


def cells(config: CompareConfig, seeds: tuple[int, ...] | None = None) -> list[Cell]:
    """One cell per robot x (models + oracle) x planner x seed, named ROBOT-MODEL-PLANNER-seedK, each
    config resolved. Raises MjlearnError for any name or value no cell can run."""
    return [c.cell for c in study_cells(study_of(config, seeds))]


def compare(
    config: CompareConfig,
    out_dir: Path,
    options: GridOptions = GridOptions(),
    log=None,
    command: str | None = None,
    seeds: tuple[int, ...] | None = None,
) -> list[dict]:
    """Run the comparison's study over `seeds` (as `study_of`) and write its outputs and compare.png
    into out_dir; return the rows.

    With `options.resume`, `log` (a callable taking a line) hears how many cells are reused and how
    many are rerun because their config changed; results.json records the same under "resume".
    """
    return run_study(
        study_of(config, seeds),
        Path(out_dir),
        options,
        command=command,
        log=log,
        extra_figures={"compare.png": plot_comparison},
    )
