"""Comparisons: robots x models x planners x controllers x seeds (the oracle always included, flying MPC),
as a table and a plot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjlearn.dynamics import ORACLE
from mjlearn.evaluation.experiment_plots import plot_comparison
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import Cell, GridOptions, run_grid
from mjlearn.experiments.run import run_experiment
from mjlearn.fileio import atomic_write, write_json


def cells(config: CompareConfig) -> list[Cell]:
    """One cell per robot x (models + oracle) x planner x controller x seed.

    The oracle flies MPC only (a policy is trained on a learned model), and a bptt policy uses no
    planner, so it gets one cell per seed under the first planner. Cells of MPC keep their
    historical names (ROBOT-MODEL-PLANNER-seedK); other controllers add theirs before the seed.
    """
    grid = []
    for robot in config.robots:
        for model in (*config.models, ORACLE):
            for planner in config.planners:
                for controller in config.controllers:
                    if (model == ORACLE and controller != "mpc") or (
                        controller == "bptt" and planner != config.planners[0]
                    ):
                        continue
                    for seed in range(config.seeds):
                        run = dataclasses.replace(
                            config.base,
                            robot=robot,
                            model=model,
                            planner=planner,
                            controller=controller,
                            seed=seed,
                            task=config.task,
                            model_options=_options_for(model, config.base.model_options),
                            policy_options=_policy_options_for(controller, config.policy_options),
                            sim_threads=config.base.sim_threads or 1,  # one core per cell, as torch
                        )
                        kind = "" if controller == "mpc" else f"-{controller}"
                        grid.append(Cell(f"{Path(robot).stem}-{model}-{planner}{kind}-seed{seed}", run))
    return grid


def _options_for(model: str, options: tuple[tuple[str, object], ...]) -> tuple[tuple[str, object], ...]:
    """The model options that `model` has (a grid's --model-option epochs=50 skips lstsq and the oracle)."""
    from mjlearn.models import MODELS

    if model not in MODELS:
        return ()
    fields = {f.name for f in dataclasses.fields(MODELS[model].Config)}
    return tuple((k, v) for k, v in options if k in fields)


def _policy_options_for(
    controller: str, options: tuple[tuple[str, object], ...]
) -> tuple[tuple[str, object], ...]:
    """The policy options that `controller`'s policy has (rounds= skips bptt cells, iterations= distill)."""
    from mjlearn.policies import TRAINERS, policy_fields

    if controller not in TRAINERS:
        return ()
    return tuple((k, v) for k, v in options if k in policy_fields(controller))


def run_cell(config: RunConfig, folder: Path) -> dict:
    """A grid cell: the full stack, quietly."""
    return run_experiment(config, folder)


def compare(config: CompareConfig, out_dir: Path, options: GridOptions = GridOptions()) -> list[dict]:
    """Run the grid and write results.json, table.md and compare.png into out_dir; return the rows."""
    out_dir = Path(out_dir)
    grid = cells(config)
    results = run_grid(grid, run_cell, out_dir / "cells", options)
    rows = summarise(grid, results)
    write_json(out_dir / "results.json", {"rows": rows, "cells": results})
    with atomic_write(out_dir / "table.md", "w") as handle:
        handle.write(markdown_table(rows))
    plot_comparison(out_dir / "compare.png", rows)
    return rows


def _spread(values) -> dict:
    values = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if values.size == 0:
        return {"mean": None, "std": None}
    return {"mean": float(values.mean()), "std": float(values.std())}


def summarise(grid: list[Cell], results: dict[str, dict]) -> list[dict]:
    """One row per robot x model x planner, aggregated over seeds (failed cells count as failures)."""
    groups: dict[tuple, list[dict]] = {}
    for cell in grid:
        c = cell.config
        key = (Path(c.robot).stem, c.model, "-" if c.controller == "bptt" else c.planner, c.controller)
        groups.setdefault(key, []).append(results[cell.name])
    rows = []
    for (robot, model, planner, controller), runs in groups.items():
        ok = [r for r in runs if "error" not in r]
        rows.append(
            {
                "robot": robot,
                "model": model,
                "planner": planner,
                "controller": controller,
                "seeds": len(runs),
                "success": sum(bool(r.get("success")) for r in ok),
                "success_rate": sum(bool(r.get("success")) for r in ok) / len(runs),
                "errors": [r["error"] for r in runs if "error" in r],
                "seconds_aloft": _spread(r["seconds_aloft"] for r in ok),
                "pos_rms_m": _spread(r["pos_rms_m"] for r in ok),
                "tilt_rms_rad": _spread(r["tilt_rms_rad"] for r in ok),
                "data_seconds": _spread(r["data_seconds"] for r in ok),
                "mpc_ms_median": _spread(r.get("mpc_ms_median") for r in ok),
                "decision_ms_median": _spread(r.get("decision_ms_median") for r in ok),
                "policy_train_s": _spread(r.get("policy_train_s") for r in ok),
            }
        )
    return rows


def _fmt(spread: dict, scale: float = 1.0, digits: int = 2) -> str:
    if spread["mean"] is None:
        return "-"
    return f"{spread['mean'] * scale:.{digits}f} ± {spread['std'] * scale:.{digits}f}"


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| robot | model | planner | controller | success | seconds aloft | pos RMS (cm) | tilt RMS (deg) "
        "| data (s) | decision ms | training (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['robot']} | {r['model']} | {r['planner']} | {r['controller']} | {r['success']}/{r['seeds']} | "
            f"{_fmt(r['seconds_aloft'])} | {_fmt(r['pos_rms_m'], 100)} | {_fmt(r['tilt_rms_rad'], 180 / np.pi)} | "
            f"{_fmt(r['data_seconds'], digits=1)} | {_fmt(r['decision_ms_median'], digits=3)} | "
            f"{_fmt(r['policy_train_s'], digits=0)} |"
        )
    return "\n".join(lines) + "\n"
