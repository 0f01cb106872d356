"""Dynamics models side by side on one dataset (real flights, say): `mjlearn compare-models`.

Every model x history x seed is fitted on the same split by whole flights (train / validation /
test, or a separate test file) and judged on the held-out flights: one-step normalised MSE per
variable and per group, and open-loop k-step NMSE (fed the true actions and channels) at every k up
to the horizon, from the same start points for every model. Models whose fit does not depend on the
seed (lstsq, physics) run once: one fit, not seeds. A model may appear twice under different options:
`NAME@LABEL`, with `LABEL:KEY=VALUE` options. Results are written after every cell, so an interrupted
comparison keeps what it finished.

A row is n fits: success k/n with a 95 % Wilson interval, and the median and inter-quartile range of
every error over the successful fits. A fit that raised ("error") or whose one-step or k-step errors are
NaN or infinite ("nonfinite": it diverged) is a failure, counted in n, never dropped.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjlearn.core.fileio import atomic_write, remove_outputs, write_json
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, MjlearnError, check_seed
from mjlearn.evaluation import kstep, kstep_data, one_step, plot_kstep, variable_groups
from mjlearn.evaluation.statistics import finite, quartiles, success_summary
from mjlearn.models import MODELS, make_model, model_class
from mjlearn.robots import load_robot

BASELINE = "lstsq"  # the reference of the "vs lstsq" column: least squares at history 0
PHYSICS_BASED = ("physics", "residual")  # models whose error against real data says how the MJCF fares
GROUP_TITLES = {"attitude": "attitude", "gyro": "rates (gyro)", "accelerometer": "accelerations"}
OUTPUTS = ("results.json", "table.md", "kstep.png")
KSTEP_TOP = 10.0  # kstep.png's upper limit: a model 10x worse than the mean change leaves the frame


@dataclass(frozen=True)
class ModelSpec:
    """One entry of the comparison: a registered model under a label, with its options."""

    label: str  # how the tables name it (the model name unless given as NAME@LABEL)
    model: str  # registry name
    options: tuple[tuple[str, object], ...] = ()  # config fields


@dataclass(frozen=True)
class ModelComparisonConfig:
    """What `mjlearn compare-models` compares, and how."""

    models: tuple[ModelSpec, ...]  # the entries
    histories: tuple[int, ...] = (0,)  # history lengths K (models' history=K option; 0: none)
    seeds: int = 3  # seeds 0..seeds-1 for models whose fit is random
    split: tuple[float, float, float] = (0.65, 0.10, 0.25)  # train / validation / test fractions of flights
    split_seed: int = 0  # the seed of the split by flight
    channels: tuple[
        str, ...
    ] = ()  # data channels every model takes beside the actions (physics: dt, airborne always)
    horizon: int = 10  # k-step errors for k = 1..horizon
    starts: int = 1000  # k-step start points (at most; all there are when fewer)
    report_k: tuple[int, ...] = (1, 3, 10)  # the k the table reports
    device: str = "cpu"

    def __post_init__(self) -> None:
        if not self.models:
            raise ConfigError("compare-models needs at least one model")
        labels = [m.label for m in self.models]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"model labels must be unique, got {labels} (use NAME@LABEL)")
        for k in self.histories:
            if not isinstance(k, int) or isinstance(k, bool) or k < 0:
                raise ConfigError(f"--history values must be whole numbers >= 0, got {k!r}")
        for flag, values in (("--history", self.histories), ("--channels", self.channels)):
            repeated = [v for i, v in enumerate(values) if v in values[:i]]
            if repeated:  # a repeat would fit the same cell twice and count it as two seeds
                raise ConfigError(f"{flag}: {repeated[0]!r} is given twice")
        if not isinstance(self.seeds, int) or self.seeds < 1:
            raise ConfigError(f"--seeds must be a whole number >= 1, got {self.seeds!r}")
        check_seed(self.split_seed, "--split-seed")
        if len(self.split) != 3 or any(f < 0 for f in self.split) or not math.isclose(sum(self.split), 1.0):
            raise ConfigError(
                f"--split must be three fractions (train,validation,test) summing to 1, got {self.split}"
            )
        if self.split[0] <= 0 or self.split[1] <= 0:
            raise ConfigError(f"--split needs training and validation flights, got {self.split}")
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ConfigError(f"--horizon must be a whole number >= 1, got {self.horizon!r}")
        if not isinstance(self.starts, int) or self.starts < 2:  # the k-step error needs a spread
            raise ConfigError(f"--starts must be a whole number >= 2, got {self.starts!r}")
        if any(k < 1 or k > self.horizon for k in self.report_k):
            raise ConfigError(f"reported k {self.report_k} must lie in 1..{self.horizon}")


def parse_specs(entries, options) -> tuple[ModelSpec, ...]:
    """`NAME` or `NAME@LABEL` entries, and (target, key, value) options: target "" applies to every
    model whose config has the field, a model name to that model's entries, a label to that entry."""
    specs = []
    for entry in entries:
        name, at, label = entry.partition("@")
        if at and not label:
            raise ConfigError(f"--models entry {entry!r}: expected NAME or NAME@LABEL, the label not empty")
        model_class(name)  # UnknownNameError for an unknown model
        specs.append(ModelSpec(label or name, name))
    targets = {s.label for s in specs} | {s.model for s in specs}
    fields_of = {s.model: {f.name for f in dataclasses.fields(MODELS[s.model].Config)} for s in specs}
    for target, key, _ in options:
        if target and target not in targets:
            raise ConfigError(f"--model-option {target}:{key}=...: no model or label {target!r} in --models")
        if not target and not any(key in fields for fields in fields_of.values()):
            known = "; ".join(f"{m}: {', '.join(sorted(f))}" for m, f in fields_of.items())
            raise ConfigError(
                f"--model-option {key}: no model in this comparison has it (options of {known})"
            )
    resolved = []
    for spec in specs:
        fields = fields_of[spec.model]
        chosen = {}
        for target, key, value in options:
            if (target in ("", spec.model, spec.label)) and (key in fields or target):
                chosen[key] = value
        resolved.append(dataclasses.replace(spec, options=tuple(chosen.items())))
    return tuple(resolved)


def cells(config: ModelComparisonConfig) -> list[tuple[ModelSpec, int, int]]:
    """(entry, history, seed) for every fit the comparison makes."""
    return [
        (spec, k, seed)
        for spec in config.models
        for k in config.histories
        for seed in range(config.seeds if MODELS[spec.model].seeded else 1)
    ]


def build(spec: ModelSpec, data: Dataset, history: int, seed: int, config: ModelComparisonConfig):
    """The unfitted model of one cell (ConfigError for options it does not take)."""
    options = dict(spec.options)
    if history:
        options["history"] = history
    options = {**twin_defaults(options, data.meta.control_dt), **options}
    return make_model(
        spec.model,
        data.robot,
        data.variables,
        seed=seed,
        device=config.device,
        channels=config.channels,
        options=options,
    )


def twin_defaults(options: dict, data_dt: float | None = None) -> dict:
    """What a physics-based entry flying a robot file (`robot=PATH`, a calibrated twin) takes from that
    file unless given: its latency as the action delay (in the data's control steps of `data_dt` s,
    the nearest whole number; the file's own steps when None), and (for its motor lag, which starts
    from the history window) a history of 1. Raises RobotSpecError for a file that is not a robot."""
    if not options.get("robot"):
        return {}
    twin = load_robot(str(options["robot"]))
    seconds = twin.control_latency * twin.control_dt
    defaults = {"action_delay": twin.control_latency if not data_dt else int(round(seconds / data_dt))}
    if np.any(twin.motor_tau > 0):
        defaults["history"] = 1
    return defaults


def compare_models(
    data: Dataset,
    config: ModelComparisonConfig,
    out_dir: str | Path,
    test: Dataset | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Fit and judge every cell; write results.json (after each cell), table.md and kstep.png."""
    out_dir = Path(out_dir)
    log = log or (lambda line: print(line, file=sys.stderr))
    train, validation, test = split(data, config, test)
    grid = cells(config)
    for spec, k, seed in grid:  # fail fast on bad names, options, channels and horizons, before any fit
        model = build(spec, data, k, seed, config)
        model.transitions(train)
        kstep_data(model, test, config.horizon, shorten=False)  # the table reports k up to --horizon
    remove_outputs(out_dir, OUTPUTS)
    record = {
        "data": {
            "robot": data.robot,
            "variables": list(data.variables),
            "source_file": data.meta.source_file,
            "source_sha256": data.meta.source_sha256,
            "train": _part(train),
            "validation": _part(validation),
            "test": _part(test),
        },
        "config": _config_json(config),
        "cells": [],
    }
    for i, (spec, k, seed) in enumerate(grid, 1):
        started = time.perf_counter()
        cell = {"label": spec.label, "model": spec.model, "history": k, "seed": seed}
        try:
            model = build(spec, data, k, seed, config)
            cell["fit"] = _fit_summary(model.fit(train, validation))
            cell["one_step"] = one_step(model, test, reference=None)
            cell["kstep"] = kstep(model, test, config.horizon, config.starts, seed=0)
        except MjlearnError as error:
            cell["error"] = str(error)
        cell["seconds"] = time.perf_counter() - started
        record["cells"].append(cell)
        write_json(out_dir / "results.json", record)
        outcome = cell.get("error") or f"one-step mean NMSE {cell['one_step']['mean_nmse']:.4f}"
        log(f"[{i}/{len(grid)}] {spec.label} history {k} seed {seed}: {outcome} ({cell['seconds']:.0f} s)")
    record["rows"] = summarise(record["cells"], data.variables, config)
    record["sim_to_real"] = sim_to_real(record["rows"], data.variables)
    write_json(out_dir / "results.json", record)
    with atomic_write(out_dir / "table.md", "w") as handle:
        handle.write(markdown(record, config))
    curves = {r["name"]: r["kstep_curve"] for r in record["rows"] if r["kstep_curve"]}
    if curves:
        plot_kstep(
            curves,
            out_dir / "kstep.png",
            title=f"{data.robot}, held-out flights: open-loop k-step error (dotted: the mean change's)",
            styles=_styles(record["rows"], config),
            top=KSTEP_TOP,
        )
    return record


def split(
    data: Dataset, config: ModelComparisonConfig, test: Dataset | None
) -> tuple[Dataset, Dataset, Dataset]:
    """Train, validation and test parts by whole flights, or time blocks of fewer flights than parts (the
    test part from `test` when given)."""
    if test is not None:
        if tuple(test.variables) != tuple(data.variables) or test.robot != data.robot:
            raise ConfigError(
                f"--test-data holds {test.robot} {list(test.variables)}, not {data.robot} {list(data.variables)}"
            )
        share = config.split[0] + config.split[1]
        train, validation = data.split(
            (config.split[0] / share, config.split[1] / share), seed=config.split_seed
        )
        return train, validation, test
    fractions = config.split
    if fractions[2] <= 0:
        raise ConfigError(
            f"--split needs test flights (a third fraction > 0) or --test-data, got {fractions}"
        )
    return data.split(fractions, seed=config.split_seed)


def summarise(cells: list[dict], variables, config: ModelComparisonConfig) -> list[dict]:
    """One row per label x history over its fits: n, success k/n (95 % Wilson interval), failures by
    reason, and each error's spread (mean, std, median, IQR) over the successful fits."""
    groups = variable_groups(variables)
    rows = []
    keys = list(dict.fromkeys((c["label"], c["model"], c["history"]) for c in cells))
    baseline = _baseline(cells)
    for label, model, k in keys:
        runs = [c for c in cells if (c["label"], c["history"]) == (label, k)]
        outcomes = [failure_reason(c) for c in runs]
        ok = [c for c, reason in zip(runs, outcomes) if reason is None]
        row = {
            "name": label if len(config.histories) == 1 else f"{label} h={k}",
            "label": label,
            "model": model,
            "history": k,
            "seeds": len(runs),
            "deterministic": not MODELS[model].seeded,  # fitted once: one fit, not a seed
            **success_summary([reason is None for reason in outcomes]),
            "failures": dict(Counter(reason for reason in outcomes if reason)),
            "nonfinite": outcomes.count("nonfinite"),
            "errors": [c["error"] for c in runs if "error" in c],
            "seconds": _spread(c["seconds"] for c in runs),
            "one_step": {v: _spread(c["one_step"]["nmse"][v] for c in ok) for v in variables},
            "one_step_groups": {
                g: _spread(_mean(c["one_step"]["nmse"][v] for v in members) for c in ok)
                for g, members in groups.items()
            },
            "one_step_mean": _spread(c["one_step"]["mean_nmse"] for c in ok),
            "kstep": {
                str(kk): {
                    "groups": {
                        g: _spread(c["kstep"]["groups"].get(g, [None] * kk)[kk - 1] for c in ok)
                        for g in groups
                    },
                    "mean": _spread(_mean(c["kstep"]["nmse"][v][kk - 1] for v in variables) for c in ok),
                }
                for kk in config.report_k
            },
            "kstep_curve": _curve(ok),
            "crosses_1": _crossing(ok, variables),
        }
        mean = row["one_step_mean"]["mean"]
        row["vs_lstsq"] = None if mean is None or not baseline else mean / baseline - 1.0
        rows.append(row)
    return rows


def failure_reason(cell: dict) -> str | None:
    """Why a fit failed (None if it did not): "error" when it raised, "nonfinite" when any of its
    one-step or k-step errors is NaN or infinite (a diverged fit or rollout)."""
    if "error" in cell:
        return "error"
    errors = [*cell["one_step"]["mse"].values(), *(e for v in cell["kstep"]["rmse"].values() for e in v)]
    return None if all(finite(e) for e in errors) else "nonfinite"


def sim_to_real(rows: list[dict], variables) -> list[dict]:
    """For physics-based rows: per variable, the share of the real one-step change's variance the
    prediction explains (1 - NMSE; negative: worse than predicting the average change)."""
    table = []
    for row in rows:
        if row["model"] not in PHYSICS_BASED:
            continue
        explained = {
            v: None if row["one_step"][v]["mean"] is None else 1.0 - row["one_step"][v]["mean"]
            for v in variables
        }
        table.append({"name": row["name"], "model": row["model"], "explained": explained})
    return table


def markdown(record: dict, config: ModelComparisonConfig) -> str:
    """table.md: the comparison per group, then per variable, then the sim-to-real shares."""
    rows, data = record["rows"], record["data"]
    groups = list(rows[0]["one_step_groups"]) if rows else []
    ks = [str(k) for k in config.report_k]
    test = data["test"]
    lines = [
        f"Held-out: {test['flights']} flights, {test['episodes']} episodes, {test['transitions']} transitions "
        f"(train {data['train']['flights']} flights, validation {data['validation']['flights']}); "
        "NMSE = MSE / variance of the true change, median [inter-quartile range] over the fits that "
        "succeeded; a fit that raised or diverged (NaN or infinite errors) is a failure, counted in n. "
        "A deterministic model is fitted once.",
        "",
        "| model | fits ok | 95 % CI | one-step "
        + " | one-step ".join(GROUP_TITLES.get(g, g) for g in groups)
        + " | one-step mean | vs lstsq | "
        + " | ".join(f"{k}-step mean" for k in ks)
        + " | NMSE > 1 from k |",
        "|---" * (6 + len(groups) + len(ks)) + "|",
    ]
    for r in rows:
        low, high = r["success_ci95"]
        cells = [r["name"], _outcome(r), "deterministic" if r["deterministic"] else f"{low:.2f}-{high:.2f}"]
        cells += [_fmt(r["one_step_groups"][g]) for g in groups]
        cells += [_fmt(r["one_step_mean"]), "-" if r["vs_lstsq"] is None else f"{100 * r['vs_lstsq']:+.1f} %"]
        cells += [_fmt(r["kstep"][k]["mean"]) for k in ks]
        cells.append(f"> {config.horizon}" if r["crosses_1"] is None else str(r["crosses_1"]))
        lines.append("| " + " | ".join(cells) + " |")
    variables = data["variables"]
    lines += [
        "",
        "One-step NMSE per variable (median over the fits that succeeded):",
        "",
        "| model | " + " | ".join(variables) + " |",
    ]
    lines.append("|---" * (1 + len(variables)) + "|")
    for r in rows:
        lines.append(
            "| " + " | ".join([r["name"], *(_fmt(r["one_step"][v], iqr=False) for v in variables)]) + " |"
        )
    if record["sim_to_real"]:
        lines += [
            "",
            "Share of the real one-step change explained (1 - NMSE; negative: worse than the mean change):",
            "",
            "| model | " + " | ".join(variables) + " |",
            "|---" * (1 + len(variables)) + "|",
        ]
        for s in record["sim_to_real"]:
            values = ["-" if s["explained"][v] is None else f"{s['explained'][v]:.2f}" for v in variables]
            lines.append("| " + " | ".join([s["name"], *values]) + " |")
    errors = [f"- {r['name']}: {e}" for r in rows for e in r["errors"]]
    if errors:
        lines += ["", "Failed fits:", *errors]
    return "\n".join(lines) + "\n"


# -- helpers ---------------------------------------------------------------------------------------
def _part(data: Dataset) -> dict:
    return {"flights": data.n_flights, "episodes": data.n_episodes, "transitions": data.n_transitions}


def _config_json(config: ModelComparisonConfig) -> dict:
    out = dataclasses.asdict(config)
    out["models"] = [{"label": s.label, "model": s.model, "options": dict(s.options)} for s in config.models]
    return out


def _styles(rows: list[dict], config: ModelComparisonConfig) -> dict[str, dict]:
    """One colour per label, one line style per history length."""
    labels = list(dict.fromkeys(r["label"] for r in rows))
    dashes = ("-", "--", ":", "-.")
    return {
        r["name"]: {
            "color": f"C{labels.index(r['label']) % 10}",
            "ls": dashes[config.histories.index(r["history"]) % len(dashes)],
        }
        for r in rows
    }


def _baseline(cells: list[dict]) -> float | None:
    values = [
        c["one_step"]["mean_nmse"]
        for c in cells
        if c["model"] == BASELINE and c["history"] == 0 and failure_reason(c) is None
    ]
    return _mean(values)


def _curve(ok: list[dict]) -> dict | None:
    """The seeds' mean k-step curve per group, in evaluation.kstep's layout (for plot_kstep)."""
    if not ok:
        return None
    groups = ok[0]["kstep"]["groups"]
    return {
        "k": ok[0]["kstep"]["k"],
        "groups": {g: np.nanmean([c["kstep"]["groups"][g] for c in ok], axis=0).tolist() for g in groups},
    }


def _crossing(ok: list[dict], variables) -> int | None:
    """The first k at which the fits' mean k-step NMSE (mean over variables) exceeds 1, the error of
    predicting the mean change; None when it stays at or below 1 up to the horizon (or no fit succeeded)."""
    if not ok:
        return None
    horizon = len(ok[0]["kstep"]["k"])
    curve = [_mean(_mean(c["kstep"]["nmse"][v][k] for v in variables) for c in ok) for k in range(horizon)]
    return next((k + 1 for k, value in enumerate(curve) if value is not None and value > 1.0), None)


def _mean(values) -> float | None:
    """The mean of the finite values (None where a variable's change is too small to normalise by)."""
    kept = [v for v in values if finite(v)]
    return float(np.mean(kept)) if kept else None


def _spread(values) -> dict:
    """Mean, std, median and inter-quartile range of the finite values (None for each when none)."""
    kept = [float(v) for v in values if finite(v)]
    spread = quartiles(kept)
    if not kept:
        return {"mean": None, "std": None, "median": None, "iqr": None, "n": 0}
    return {
        "mean": float(np.mean(kept)),
        "std": float(np.std(kept)),
        "median": spread["median"],
        "iqr": [spread["q1"], spread["q3"]],
        "n": spread["n"],
    }


def _outcome(row: dict) -> str:
    """The fits-ok cell: k/n, and the failures by reason."""
    failures = ", ".join(f"{reason} {n}" for reason, n in sorted(row["failures"].items()))
    return f"{row['success']}/{row['n']}" + (f" ({failures})" if failures else "")


def _fmt(spread: dict, iqr: bool = True) -> str:
    """A spread as its median, with the inter-quartile range when there are several values."""
    if spread["median"] is None:
        return "-"
    if not iqr or spread["n"] < 2:
        return f"{spread['median']:.3f}"
    low, high = spread["iqr"]
    return f"{spread['median']:.3f} [{low:.3f}, {high:.3f}]"


def _fit_summary(history: dict) -> dict:
    """A fit history without its long per-epoch curves (results.json keeps the summary numbers)."""
    return {k: v for k, v in history.items() if not isinstance(v, list) or len(v) <= 12}
