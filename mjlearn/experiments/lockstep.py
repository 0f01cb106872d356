"""Lockstep runs: several runs' models fitted in one stacked fit and their evaluation flights flown
together, one batched plan per step.

`run_in_lockstep(configs, folders)` is a study's batch of cells (`--lockstep auto`, the default of
`study` and `compare`, locally and inside each Ray task): each run explores on its own
(`run.explore_run`), then the runs' first fits run as one stacked network where their models stack
(`fit_together`, mjlearn.models.stacked: one model class, config and device; each model with its own
data, seed and best epoch), then each flies its rounds on its own (`run.fitted_run`), then the
evaluation flights of all of them (runs x eval_episodes) fly in lockstep (mjlearn.sim.lockstep,
mjlearn.mpc.lockstep), each with its own controller, start and sensor stream, then each run writes
its outputs (`run.finish_run`). Each flight is the one its run flies alone on the same model, to
float32 rounding (tests/test_lockstep.py). A stacked fit is the fit alone to float32 rounding at
first, but over a long fit (the default 300 epochs) that rounding grows as it does between two
machines: the models are then statistically indistinguishable from the fits alone, not equal
(tests/test_lockstep_fit.py), so a cell's metrics match `--lockstep off` within the seed-to-seed
spread. A decision's wall time in a batch is its share of the batch's (`decision_ms_median`,
`mpc_ms_median`); each flight's metrics say `lockstep` (flights in its batch), each stacked fit's
`fit` says `stacked` (models in the fit).

Runs share a batch when `lockstep_key` matches: robot, task, model class, planner and its options,
the flight's settings (objective, offset-free, terminal cost, guide, seconds, sensors, device). Runs
that fly something else than MPC, delay actions by their decision time or size their samples in real
time fly alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import torch

from mjlearn.errors import MjlearnError
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import (
    Flight,
    flight_env,
    flight_episode,
    flight_result,
    make_flight_controller,
)
from mjlearn.experiments.grid import Cell
from mjlearn.experiments.run import (
    PreparedRun,
    evaluate,
    explore_run,
    finish_run,
    fitted_run,
    new_model,
    summarise_fit,
)
from mjlearn.models.stacked import fit_stacked, stackable
from mjlearn.mpc.lockstep import LockstepMPC
from mjlearn.sim.lockstep import run_lockstep

LOCKSTEP = ("auto", "off")  # --lockstep: batch the cells that allow it, or run every cell alone


def lockstep_key(config: RunConfig) -> tuple | None:
    """What runs must share to fly their evaluation flights in one batch; None: this run flies alone."""
    c = config.resolve()
    if c.controller != "mpc" or c.compute_delay or c.realtime:
        return None
    return (
        c.robot,
        c.task,
        c.task_options,
        c.model,
        c.planner,
        c.planner_options,
        c.objective,
        c.offset_free,
        c.offset_window,
        c.terminal_cost,
        c.lqr_guide,
        c.seconds,
        c.obs,
        c.noise,
        c.device,
        c.sim_threads,
        c.oracle_physics_steps,
    )


def lockstep_batches(cells: Sequence[Cell], workers: int) -> list[list[Cell]]:
    """The cells in batches that fly together: those of one `lockstep_key`, in batches of at most a
    `workers`-th of the cells that may batch (so every worker gets work), each other cell alone."""
    groups: dict[tuple, list[Cell]] = {}
    alone: list[list[Cell]] = []
    for cell in cells:
        key = lockstep_key(cell.config) if isinstance(cell.config, RunConfig) else None
        if key is None:
            alone.append([cell])
        else:
            groups.setdefault(key, []).append(cell)
    batching = sum(len(group) for group in groups.values())
    size = max(1, math.ceil(batching / max(1, workers)))
    batches = [group[i : i + size] for group in groups.values() for i in range(0, len(group), size)]
    return batches + alone


def run_in_lockstep(configs: Sequence[RunConfig], folders: Sequence[Path]) -> list[dict]:
    """Run each config into its folder, their first fits stacked and their evaluation flights in one
    lockstep batch; each run's metrics, or {"error": ...} for a run that failed before its flights
    (the others go on)."""
    results: list[dict | None] = [None] * len(configs)
    explored: list[tuple[int, PreparedRun]] = []
    for index, (config, folder) in enumerate(zip(configs, folders)):
        try:
            explored.append((index, explore_run(config, folder)))
        except MjlearnError as error:
            results[index] = _error(error)
    prepared: list[tuple[int, PreparedRun]] = []
    for (index, run), fitted in zip(explored, fit_together([run for _, run in explored])):
        try:
            if isinstance(fitted, MjlearnError):
                raise fitted
            prepared.append((index, fitted_run(run, *fitted)))
        except MjlearnError as error:
            results[index] = _error(error)
    if len(prepared) == 1:  # nothing to share a batch with
        flights = [evaluate(prepared[0][1])]
    else:
        flights = fly_together([run for _, run in prepared]) if prepared else []
    for (index, run), flown in zip(prepared, flights):
        results[index] = finish_run(run, flown)
    return results


def _error(error: MjlearnError) -> dict:
    return {"error": f"{type(error).__name__}: {error}"}


def fit_together(runs: Sequence[PreparedRun]) -> list[tuple[object, dict] | MjlearnError]:
    """Each explored run's first fit: (model, fit summary), or the error that stopped it. Runs whose
    models stack (mjlearn.models.stacked: one class, config and device) fit as one stacked network,
    `fit["stacked"]` saying how many; the others (and a group of one) fit alone; the oracle fits nothing."""
    fits: list[tuple[object, dict] | MjlearnError | None] = [None] * len(runs)
    groups: dict[tuple, list[tuple[int, object, object, object]]] = {}
    for index, run in enumerate(runs):
        if run.data is None:
            fits[index] = (None, {})
            continue
        try:
            model, train, validation = new_model(run.config, run.data, run.device)
        except MjlearnError as error:
            fits[index] = error
            continue
        key = (type(model), model.config, str(model.device)) if stackable(model) else (index,)
        groups.setdefault(key, []).append((index, model, train, validation))
    for group in groups.values():
        if len(group) == 1:
            index, model, train, validation = group[0]
            fits[index] = _fit_alone(model, train, validation)
            continue
        indices, models, trains, validations = zip(*group)
        for index, model, outcome in zip(indices, models, fit_stacked(models, trains, validations)):
            failed = isinstance(outcome, MjlearnError)
            fits[index] = outcome if failed else (model, summarise_fit(outcome) | {"stacked": len(group)})
    return fits  # type: ignore[return-value]


def _fit_alone(model, train, validation) -> tuple[object, dict] | MjlearnError:
    try:
        return model, summarise_fit(model.fit(train, validation))
    except MjlearnError as error:
        return error


def fly_together(runs: Sequence[PreparedRun]) -> list[list[Flight]]:
    """Every run's evaluation flights in one lockstep batch, each under its own controller on its run's
    model, from its own start, in its own environment; the flights of each run, in order."""
    torch.set_num_threads(runs[0].config.torch_threads)
    flying, controllers, owners = [], [], []
    for owner, run in enumerate(runs):
        config, robot = run.config, run.robot
        for index, seeds in enumerate(run.seeds.evaluation):
            controller = make_flight_controller(config, robot, run.model, run.device, run.data)
            env = flight_env(config, robot)
            flying.append(flight_episode(config, robot, env, controller, seeds, config.video and index == 0))
            controllers.append(controller)
            owners.append(owner)
    records = run_lockstep([f.episode for f in flying], LockstepMPC(controllers))
    flights: list[list[Flight]] = [[] for _ in runs]
    for owner, flown, record, controller in zip(owners, flying, records, controllers):
        run = runs[owner]
        flight = flight_result(run.config, run.robot, flown, record, controller, controller.latencies_ms, 0.0)
        flight.metrics["lockstep"] = len(flying)
        flight.metrics["mpc_samples"] = controller.planner.config.samples
        flights[owner].append(flight)
    return flights
