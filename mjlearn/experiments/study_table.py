"""A study's numbers: one record per cell, one row per combination over its seeds, and the table.

A row's success is k of n seeds with a 95 % Wilson interval; a cell that raised counts as a failed
flight (end reason "error", with its message), never as a missing one, and so does a flight whose RMS
is NaN or infinite ("nonfinite"), whatever else it reports (docs/protocol.md).
"""

from __future__ import annotations

from collections import Counter

from mjlearn.evaluation.statistics import finite, quartiles, success_summary
from mjlearn.experiments.study_config import NAMED_AXES, StudyCell, StudyConfig
from mjlearn.mpc.dynamics import is_oracle

NOT_APPLICABLE = "—"  # an axis the combination's cells do not depend on (the oracle on data size)
RMS_KEYS = ("pos_rms_m", "tilt_rms_rad")  # a flight with either non-finite failed


def records(grid: list[StudyCell], results: dict[str, dict]) -> list[dict]:
    """One record per cell: name, the axis values it depends on, seed, resolved config, the seconds of
    exploration flight it asked for (0 for the oracle) and metrics.

    A cell that raised is a failed flight whose end reason is "error" and whose `error` says why.
    """
    out = []
    for cell in grid:
        metrics = results[cell.name]
        if "error" in metrics:
            metrics = {"success": False, "end_reason": "error", "error": metrics["error"]}
        config = cell.config.resolve()
        explores = not is_oracle(config.model)
        budget = config.explore_episodes * config.explore_steps * config.robot_spec().control_dt
        out.append(
            {
                "name": cell.name,
                "axes": dict(cell.axes),
                "seed": cell.seed,
                "config": config.to_json(),
                "explore_seconds": budget if explores else 0.0,
                "metrics": metrics,
            }
        )
    return out


def nonfinite(metrics: dict) -> bool:
    """Whether a flown cell's position or tilt RMS is NaN or infinite (it diverged)."""
    return "error" not in metrics and not all(finite(metrics.get(k)) for k in RMS_KEYS)


def failure_reason(metrics: dict) -> str | None:
    """Why a flight failed (None if it succeeded): the loop's end reason, "strayed" when it flew the whole
    time but left the task's bound, "nonfinite" when it claims success with a NaN or infinite RMS, or
    "error" when the cell raised."""
    if metrics.get("success"):
        return "nonfinite" if nonfinite(metrics) else None
    reason = metrics.get("end_reason", "error")
    return "strayed" if reason == "time_limit" else reason


def summarise(cell_records: list[dict]) -> list[dict]:
    """One row per combination, over its seeds: n, success k/n with a 95 % Wilson interval, position
    and tilt RMS over the successful seeds (`rms_median`, `rms_iqr`: the position's), seconds aloft, MPC
    latency and data over all that flew; every failure counted by reason, `nonfinite` the diverged."""
    groups: dict[tuple, list[dict]] = {}
    for record in cell_records:
        groups.setdefault(tuple(record["axes"].items()), []).append(record)
    rows = []
    for axes, group in groups.items():
        metrics = [r["metrics"] for r in group]
        flown = [m for m in metrics if "error" not in m]
        won = [m for m in flown if failure_reason(m) is None]
        position = quartiles(m["pos_rms_m"] for m in won)
        rows.append(
            {
                "axes": dict(axes),
                "seeds": len(metrics),
                **success_summary([failure_reason(m) is None for m in metrics]),
                "rms_median": position["median"],
                "rms_iqr": None if position["median"] is None else [position["q1"], position["q3"]],
                "nonfinite": sum(map(nonfinite, metrics)),
                "pos_rms_m": position,
                "tilt_rms_rad": quartiles(m["tilt_rms_rad"] for m in won),
                "seconds_aloft": quartiles(m["seconds_aloft"] for m in flown),
                "mpc_ms_median": quartiles(m.get("mpc_ms_median") for m in flown),  # MPC flights only
                "decision_ms_median": quartiles(m.get("decision_ms_median") for m in flown),
                "realtime_factor": quartiles(m.get("realtime_factor") for m in flown),  # >= 1 keeps up
                "data_seconds": quartiles(m["data_seconds"] for m in flown),
                "explore_seconds": group[0]["explore_seconds"],
                "failures": dict(Counter(r for r in map(failure_reason, metrics) if r)),
                "errors": [m["error"] for m in metrics if "error" in m],
                "cells": [r["name"] for r in group],
            }
        )
    return rows


def axis_text(value) -> str:
    """An axis value as a table shows it."""
    if isinstance(value, float):
        return f"{value:g}"
    return "none" if value is None else str(value)


def _median(spread: dict, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if spread["median"] is None else f"{spread['median'] * scale:.{digits}f}"


def _iqr(spread: dict, scale: float = 1.0, digits: int = 2) -> str:
    if spread["median"] is None:
        return "-"
    return f"{spread['median'] * scale:.{digits}f} [{spread['q1'] * scale:.{digits}f}, {spread['q3'] * scale:.{digits}f}]"


TABLE_COLUMNS = (
    "success",
    "95 % CI",
    "pos RMS cm, median [IQR] of successes",
    "seconds aloft",
    "MPC ms",
    "decision ms",
    "real-time factor",
    "data (s)",
    "failures",
)


def table_cells(row: dict, fields: list[str]) -> list[str]:
    """The table's cells of one row: axis values, then TABLE_COLUMNS."""
    low, high = row["success_ci95"]
    failures = ", ".join(f"{reason} {n}" for reason, n in sorted(row["failures"].items())) or "-"
    return [
        *(axis_text(row["axes"][f]) if f in row["axes"] else NOT_APPLICABLE for f in fields),
        f"{row['success']}/{row['seeds']}",
        f"{low:.2f}-{high:.2f}",
        _iqr(row["pos_rms_m"], 100),
        _median(row["seconds_aloft"]),
        _median(row["mpc_ms_median"], digits=1),
        _median(row["decision_ms_median"], digits=3),
        _median(row["realtime_factor"]),
        _median(row["data_seconds"], digits=1),
        failures,
    ]


def table_fields(study: StudyConfig) -> list[str]:
    """The table's axis columns: the study's axes; robot, model and planner first when they vary."""
    fields = [a.field for a in study.axes]
    return sorted(fields, key=lambda f: NAMED_AXES.index(f) if f in NAMED_AXES else len(NAMED_AXES))


def markdown_table(study: StudyConfig, rows: list[dict]) -> str:
    """table.md: one line per combination."""
    fields = table_fields(study)
    header = [*fields, *TABLE_COLUMNS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(table_cells(row, fields)) + " |" for row in rows]
    return "\n".join(lines) + "\n"
