"""Comparisons: robots x models x planners x seeds (the oracle always included), as a table and a plot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjlearn.dynamics import ORACLE
from mjlearn.evaluation.experiment_plots import plot_comparison
from mjlearn.experiments.config import CompareConfig, RunConfig, options_for_model
from mjlearn.experiments.grid import Cell, GridOptions, resume_plan, run_grid
from mjlearn.experiments.run import run_experiment
from mjlearn.fileio import atomic_write, check_output_dir, make_dir, remove_output, write_json

OUTPUTS = ("results.json", "table.md", "compare.png")  # results.json first removed, then written last


def cells(config: CompareConfig) -> list[Cell]:
    """One cell per robot x (models + oracle) x planner x seed, each config resolved (so that its resume
    hash covers what it will run). Raises MjlearnError for any name or value no cell can run."""
    grid = []
    for robot in config.robots:
        for model in (*config.models, ORACLE):
            for planner in config.planners:
                for seed in range(config.seeds):
                    run = dataclasses.replace(
                        config.base,
                        robot=robot,
                        model=model,
                        planner=planner,
                        seed=seed,
                        task=config.task,
                        model_options=_options_for(model, config.all_model_options),
                        sim_threads=config.base.sim_threads or 1,  # one core per cell, as torch
                    )
                    grid.append(Cell(f"{Path(robot).stem}-{model}-{planner}-seed{seed}", run.resolve()))
    return grid


def _options_for(model: str, options: tuple[tuple[str, object], ...]) -> tuple[tuple[str, object], ...]:
    """The model options that `model` has (a grid's --model-option epochs=50 skips lstsq and the oracle;
    CompareConfig refuses a key that no model of the grid has)."""
    return tuple(options_for_model(model, dict(options)).items())


def run_cell(config: RunConfig, folder: Path) -> dict:
    """A grid cell: the full stack, quietly."""
    return run_experiment(config, folder)


def compare(
    config: CompareConfig, out_dir: Path, options: GridOptions = GridOptions(), log=None
) -> list[dict]:
    """Run the grid and write results.json, table.md and compare.png into out_dir; return the rows.

    With `options.resume`, `log` (a callable taking a line) hears how many cells are reused and how
    many are rerun because their config changed; results.json records the same under "resume".
    """
    out_dir = Path(out_dir)
    grid = cells(config)
    check_output_dir(out_dir / "cells")
    make_dir(out_dir)
    remove_output(out_dir / "results.json")  # the folder is complete again when this grid has finished
    plan = resume_plan(grid, out_dir / "cells") if options.resume else None
    if plan is not None and log is not None:
        log(plan.line())
    results = run_grid(grid, run_cell, out_dir / "cells", options)
    rows = summarise(grid, results)
    with atomic_write(out_dir / "table.md", "w") as handle:
        handle.write(markdown_table(rows))
    plot_comparison(out_dir / "compare.png", rows)
    resume = None if plan is None else {k: len(getattr(plan, k)) for k in ("reused", "rerun", "missing")}
    write_json(out_dir / "results.json", {"rows": rows, "cells": results, "resume": resume})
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
        groups.setdefault((Path(c.robot).stem, c.model, c.planner), []).append(results[cell.name])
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
                "mpc_ms_median": _spread(r["mpc_ms_median"] for r in ok),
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
