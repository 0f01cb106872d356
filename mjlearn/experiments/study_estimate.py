"""How long a study will take, before it runs: a cost model of one cell, scaled by finished cells.

A cell is exploration (per control step and physics step), a fit (per transition, epoch and member),
and a flight (per decision: one batched model call per horizon step, or horizon x samples x physics
steps on the oracle). The constants were measured on a 2-core Xeon VM with one torch thread per cell;
where the output folder already holds finished cells, their measured wall times rescale the model to
this machine, and they are not counted again.
"""

from __future__ import annotations

import heapq
import os
from dataclasses import dataclass
from pathlib import Path

from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.grid import GridOptions, completed, config_hash
from mjlearn.experiments.study_config import StudyCell
from mjlearn.mpc.dynamics import is_oracle

CELL_FIXED_S = 2.0  # loading the robot and task, writing data, model and flight, two plots
STEP_S, PHYSICS_STEP_S = 4e-4, 1e-5  # exploration: per control step (PID, recorder), per physics step
FIT_S = {
    "lstsq": 0.0,
    "mlp": 1.6e-5,
    "ensemble": 1.4e-5,
    "structured": 2.4e-5,
    "gp": 2e-4,
}  # per sample-epoch
FIT_FIXED_S = {"lstsq": 0.2, "gp": 12.0}  # a fit's own cost (lstsq's solve, the GP's kernel)
CALL_S = {"lstsq": 1.4e-4, "mlp": 4.3e-4, "ensemble": 2.5e-3, "structured": 6.5e-4, "gp": 5e-2}  # per call
ORACLE_STEP_S = 5e-6  # one physics step of one candidate in mujoco.rollout, one thread
WORKER_START_S = 6.0  # a fresh worker process importing torch, mujoco and dm_control


def cell_seconds(config: RunConfig) -> float:
    """The cost model's seconds for one cell (its config resolved)."""
    from mjlearn.models import MODELS, config_from_dict

    config = config.resolve()
    robot = config.robot_spec()
    planner = config.planner_settings(robot)
    # the rounds' training flights and the evaluation flights
    decisions = (config.iterations + config.eval_episodes) * config.seconds / robot.control_dt
    if is_oracle(config.model):
        per_decision = planner.samples * planner.horizon * robot.n_substeps * ORACLE_STEP_S
        return CELL_FIXED_S + decisions * per_decision
    transitions = config.explore_episodes * config.explore_steps
    explore = transitions * (STEP_S + robot.n_substeps * PHYSICS_STEP_S)
    options = config_from_dict(MODELS[config.model], dict(config.model_options))
    epochs = getattr(options, "epochs", 1) * getattr(options, "members", 1)
    flown = config.iterations * config.seconds / robot.control_dt  # flights added to the data
    fits = sum(0.85 * (transitions + k * flown) for k in range(config.iterations + 1))
    fit = FIT_FIXED_S.get(config.model, 0.0) + fits * epochs * FIT_S.get(config.model, 2e-5)
    per_decision = planner.horizon * planner.iterations * CALL_S.get(config.model, 1e-3)
    return CELL_FIXED_S + explore + fit + decisions * per_decision


@dataclass(frozen=True)
class Estimate:
    """A study's expected wall time."""

    cells: int  # cells in the study
    done: int  # already complete in the output folder (skipped with --resume)
    workers: int
    seconds: float  # expected wall time of the cells still to run
    scale: float  # measured / modelled time of the finished cells (1 when none)
    calibrated: int = 0  # finished cells in the folder that set `scale` (with or without --resume)

    def line(self) -> str:
        basis = (
            f"the cost model scaled x{self.scale:.2f} to the {self.calibrated} finished cells"
            if self.calibrated
            else "the cost model of a 2-core reference machine; finished cells would calibrate it"
        )
        duration = f"{self.seconds:.0f} s" if self.seconds < 90 else f"{self.seconds / 60:.0f} min"
        return (
            f"estimate: {self.cells} cells, {self.done} complete, {self.cells - self.done} to run: about "
            f"{duration} on {self.workers} worker{'s' if self.workers > 1 else ''} ({basis})"
        )


def estimate(grid: list[StudyCell], out_dir: Path, options: GridOptions) -> Estimate:
    """The wall time of running `grid` into out_dir with these options (cells finished there with the
    same config are only skipped, and only counted as done, with --resume)."""
    workers = options.workers or os.cpu_count() or 1
    modelled, measured, todo, calibrated = 0.0, 0.0, [], 0
    for cell in grid:
        seconds = cell_seconds(cell.config)
        metrics = completed(Path(out_dir) / "cells" / cell.name, config_hash(cell.config))
        if metrics is not None and "wall_s" in metrics:
            modelled, measured, calibrated = modelled + seconds, measured + metrics["wall_s"], calibrated + 1
            if options.resume:
                continue
        todo.append(seconds)
    scale = measured / modelled if modelled > 0 else 1.0
    finish = [0.0] * min(workers, max(1, len(todo)))  # the pool hands out cells in order
    for seconds in todo:
        heapq.heapreplace(finish, finish[0] + seconds * scale)
    start = WORKER_START_S if todo else 0.0
    done = len(grid) - len(todo)
    return Estimate(len(grid), done, workers, start + max(finish), scale, calibrated)


__all__ = ["Estimate", "cell_seconds", "estimate"]
