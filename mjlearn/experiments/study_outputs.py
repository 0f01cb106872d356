"""A study's outputs: the files made of its records (one per cell) and rows (one per combination).

Written in this order, each atomically: `table.md`, `curves.png`, `heatmap.png` (when two axes are
numeric), any extra figure (compare.png), `index.html`, and `results.json` last (every cell's resolved
config and metrics, and the rows): the folder is complete when results.json is there. A figure or the page
that fails costs nothing else: the failure is recorded in results.json under `failed_outputs`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mjlearn
from mjlearn.core.fileio import atomic_write, remove_output, write_json
from mjlearn.evaluation.study_plots import plot_curves, plot_heatmap
from mjlearn.experiments.protocol import seed_set
from mjlearn.experiments.study_config import StudyConfig
from mjlearn.experiments.study_page import write_page
from mjlearn.experiments.study_table import (
    TABLE_COLUMNS,
    markdown_table,
    summarise,
    table_cells,
    table_fields,
)

RESULTS_FILE = "results.json"
OUTPUTS = (RESULTS_FILE, "table.md", "curves.png", "heatmap.png", "index.html")


def study_json(study: StudyConfig, command: str | None) -> dict:
    """What the study was: its axes, seeds, base config and the command that ran it."""
    return {
        "command": command,
        "axes": [{"field": a.field, "values": list(a.values)} for a in study.axes],
        "seeds": len(study.seeds),  # how many; seed_list says which, seed_set from which set
        "seed_list": list(study.seeds),
        "seed_set": seed_set(study.seeds),
        "base": study.base.to_json(),
        "mjlearn_version": mjlearn.__version__,
    }


def figure_title(study: StudyConfig) -> str:
    """What the figures hold besides their axes: the fixed robot and task (unless varied), the seeds
    (how many, and from which protocol set)."""
    fixed = [getattr(study.base, f) for f in ("robot", "task") if f not in [a.field for a in study.axes]]
    varied = any(a.field == "seconds" for a in study.axes)
    seconds = "" if varied or study.base.seconds is None else f", {study.base.seconds:g} s flights"
    named = seed_set(study.seeds)
    kind = f"{named} " if named in ("report", "tuning") else ""
    seeds = f"{len(study.seeds)} {kind}seed{'s' if len(study.seeds) != 1 else ''}"
    return f"{' '.join(Path(str(v)).stem for v in fixed)} ({seeds}{seconds})".strip()


def write_outputs(
    out_dir: Path,
    study: StudyConfig,
    cell_records: list[dict],
    command: str | None = None,
    timing: dict | None = None,
    resume: dict | None = None,
    extra_figures: dict[str, Callable[[Path, list[dict]], object]] | None = None,
) -> tuple[list[dict], dict[str, str]]:
    """Write table.md, the figures (curves.png, heatmap.png, then `extra_figures`: file name ->
    plot(path, rows), returning the path it wrote or None when it had nothing to draw), index.html and
    results.json into out_dir; return the rows and the outputs that failed (file name -> reason)."""
    rows = summarise(cell_records)
    with atomic_write(out_dir / "table.md", "w") as handle:
        handle.write(markdown_table(study, rows))
    figures, failed = _figures(out_dir, study, rows, extra_figures)
    fields = table_fields(study)
    try:
        write_page(
            out_dir,
            f"mjlearn study: {out_dir.resolve().name}",
            command,
            [*fields, *TABLE_COLUMNS],
            [table_cells(row, fields) for row in rows],
            rows,
            cell_records,
            figures,
        )
    except Exception as error:
        failed["index.html"] = _reason(error)
    timing = {**(timing or {}), "cells_wall_s": sum(r["metrics"].get("wall_s", 0.0) for r in cell_records)}
    results = {
        "study": study_json(study, command),
        "cells": cell_records,
        "rows": rows,
        "timing": timing,
        "resume": resume,
        "failed_outputs": failed,
    }
    write_json(out_dir / RESULTS_FILE, results)
    return rows, failed


def _figures(
    out_dir: Path,
    study: StudyConfig,
    rows: list[dict],
    extra_figures: dict[str, Callable[[Path, list[dict]], object]] | None,
) -> tuple[list[str], dict[str, str]]:
    """Draw curves.png, heatmap.png (two numeric axes) and `extra_figures`; return the files drawn and
    the ones that failed (name -> reason). A figure not drawn leaves no stale file of an earlier study."""
    numeric = [a.field for a in study.axes if a.numeric]
    title = figure_title(study)
    steps: dict[str, Callable[[Path], object]] = {
        "curves.png": lambda path: plot_curves(path, rows, numeric, title)
    }
    if len(numeric) >= 2:
        steps["heatmap.png"] = lambda path: plot_heatmap(path, rows, numeric[:2], title)
    for name, plot in (extra_figures or {}).items():
        steps[name] = lambda path, plot=plot: plot(path, rows)
    figures, failed = [], {}
    for name, draw in steps.items():
        try:
            drawn = draw(out_dir / name)
        except Exception as error:  # a figure that cannot be drawn costs nothing else
            failed[name], drawn = _reason(error), None
        if drawn is None:  # not drawn (a heatmap with nothing on both axes): no stale one either
            remove_output(out_dir / name)
        else:
            figures.append(name)
    if "heatmap.png" not in steps:
        remove_output(out_dir / "heatmap.png")  # an earlier study's would mislead
    return figures, failed


def _reason(error: Exception) -> str:
    """An output's failure as one line: the error's type and message."""
    return f"{type(error).__name__}: {' '.join(str(error).split())}"
