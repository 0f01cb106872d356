"""Comparisons: robots x models x planners x seeds (the oracle always included), as a table and a plot."""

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


def _flown(run: RunConfig) -> str:
    """What flew a cell: its planner for MPC, else the controller (an LQR has no planner)."""
    return run.planner if run.controller == "mpc" else run.controller


def cells(config: CompareConfig) -> list[Cell]:
    """One cell per robot x (models + oracle) x planner x seed (one "planner" for a controller without)."""
    planners = config.planners if config.base.controller == "mpc" else config.planners[:1]
    grid = []
    for robot in config.robots:
        for model in (*config.models, ORACLE):
            for planner in planners:
                for seed in range(config.seeds):
                    run = dataclasses.replace(
                        config.base,
                        robot=robot,
                        model=model,
                        planner=planner,
                        seed=seed,
                        task=config.task,
                        model_options=_options_for(model, config.base.model_options),
                        sim_threads=config.base.sim_threads or 1,  # one core per cell, as torch
                    )
                    grid.append(Cell(f"{Path(robot).stem}-{model}-{_flown(run)}-seed{seed}", run))
    return grid


def _options_for(model: str, options: tuple[tuple[str, object], ...]) -> tuple[tuple[str, object], ...]:
    """The model options that `model` has (a grid's --model-option epochs=50 skips lstsq and the oracle)."""
    from mjlearn.models import MODELS

    if model not in MODELS:
        return ()
    fields = {f.name for f in dataclasses.fields(MODELS[model].Config)}
    return tuple((k, v) for k, v in options if k in fields)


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
        groups.setdefault((Path(c.robot).stem, c.model, _flown(c)), []).append(results[cell.name])
    rows = []
    for (robot, model, planner), runs in groups.items():
        ok = [r for r in runs if "error" not in r]
        rows.append(
            {
                "robot": robot,
                "model": model,
                "planner": planner,
                "seeds": len(runs),
                "success": sum(bool(r.get("success")) for r in ok),
                "success_rate": sum(bool(r.get("success")) for r in ok) / len(runs),
                "errors": [r["error"] for r in runs if "error" in r],
                "seconds_aloft": _spread(r["seconds_aloft"] for r in ok),
                "pos_rms_m": _spread(r["pos_rms_m"] for r in ok),
                "tilt_rms_rad": _spread(r["tilt_rms_rad"] for r in ok),
                "data_seconds": _spread(r["data_seconds"] for r in ok),
                "mpc_ms_median": _spread(r.get("mpc_ms_median") for r in ok),
            }
        )
    return rows


def _fmt(spread: dict, scale: float = 1.0, digits: int = 2) -> str:
    if spread["mean"] is None:
        return "-"
    return f"{spread['mean'] * scale:.{digits}f} ± {spread['std'] * scale:.{digits}f}"


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| robot | model | planner | success | seconds aloft | pos RMS (cm) | tilt RMS (deg) | data (s) | MPC ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['robot']} | {r['model']} | {r['planner']} | {r['success']}/{r['seeds']} | "
            f"{_fmt(r['seconds_aloft'])} | {_fmt(r['pos_rms_m'], 100)} | {_fmt(r['tilt_rms_rad'], 180 / np.pi)} | "
            f"{_fmt(r['data_seconds'], digits=1)} | {_fmt(r['mpc_ms_median'], digits=1)} |"
        )
    return "\n".join(lines) + "\n"
