"""A study's definition: axes over any fields of the run config, seeds, and the cells they make.

An axis is a `RunConfig` field (`explore_episodes`, `obs`, `noise`, `robot`, `model`, ...), a model
option (`model.epochs`) or a planner option (`planner.samples`), with the values it takes. A study
crosses every axis and runs each combination over `seeds` (the protocol's report seeds unless told
otherwise: docs/protocol.md); each cell is one
`mjlearn run` (without video unless the base asks for it) in `OUT/cells/NAME/`.

A cell that does not depend on an axis drops it: the oracle needs no data, so it runs once per
combination of the other axes (not once per `explore_episodes` value), always on the full state
(it plans from it); a model option applies only to the models that have it. Such a row shows the
axis as not applicable, and the cell's name (which only its own values make) does not mention it,
so adding a value to an axis leaves every finished cell's name, and `--resume` reuses it.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mjlearn.core.settings import declared
from mjlearn.errors import MAX_SEED, ConfigError, UnknownNameError, check_seed
from mjlearn.experiments.config import PLANNER_FREE, POLICY_CONTROLLERS, RunConfig
from mjlearn.experiments.grid import Cell
from mjlearn.experiments.protocol import REPORT_SEEDS
from mjlearn.mpc.dynamics import is_oracle

MODEL_PREFIX, PLANNER_PREFIX = "model.", "planner."
NOT_AXES = {  # RunConfig fields a study sets another way
    "seed": "a study runs every seed of --seeds",
    "model_options": "vary one model option as an axis model.KEY",
    "planner_options": "vary one planner option as an axis planner.KEY",
    "policy_options": "fixed with --policy-option; each policy takes those it has",
}
# What the oracle does not use: it needs no exploration data and plans from the full state.
ORACLE_IGNORES = ("explore_controller", "explore_episodes", "explore_steps", "sigma", "iterations", "obs")
NAMED_AXES = ("robot", "model", "planner")  # always in a cell's name, as `mjlearn compare` named cells


def axis_fields() -> tuple[str, ...]:
    """The RunConfig fields that can be axes."""
    return tuple(f.name for f in dataclasses.fields(RunConfig) if f.name not in NOT_AXES)


@dataclass(frozen=True)
class Axis:
    """One varied setting and its values (already parsed for the field's type)."""

    field: str  # a RunConfig field, "model.KEY" or "planner.KEY"
    values: tuple  # at least one, none repeated

    def __post_init__(self) -> None:
        check_field(self.field)
        if not self.values:
            raise ConfigError(f"--vary {self.field}: the axis has no values")
        for index, value in enumerate(self.values):
            if value in self.values[:index]:
                raise ConfigError(f"--vary {self.field}: value {value!r} is given twice")

    @property
    def numeric(self) -> bool:
        """Whether every value is a number (so it has a curve and may be log-scaled)."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


def check_field(field: str) -> None:
    """Raise UnknownNameError for a field no axis can vary, ConfigError for one set another way."""
    if field in NOT_AXES:
        raise ConfigError(f"--vary {field}: {field} is not an axis: {NOT_AXES[field]}")
    if field.startswith((MODEL_PREFIX, PLANNER_PREFIX)):
        if not field.partition(".")[2]:
            raise ConfigError(f"--vary {field}: expected {field}KEY, a {field[:-1]} option")
        return
    if field not in axis_fields():
        raise UnknownNameError("study axis", field, [*axis_fields(), "model.KEY", "planner.KEY"])


def parse_axis(text: str) -> Axis:
    """`FIELD=V1,V2,...` as an Axis (values separated by `;` instead where one holds commas, as an
    observation list: `obs=full;roll,pitch,gz`). Raises ConfigError or UnknownNameError."""
    field, sep, values = text.partition("=")
    field = field.strip().replace("-", "_") if "." not in field else field.strip()
    if not sep or not field:
        raise ConfigError(f"--vary expects FIELD=V1,V2,..., got {text!r}")
    check_field(field)
    items = [v.strip() for v in values.split(";" if ";" in values else ",")]
    if not values.strip() or any(not v for v in items):
        raise ConfigError(f"--vary {field}: empty value in {values!r}: expected V1,V2,...")
    return Axis(field, tuple(parse_value(field, v) for v in items))


def parse_value(field: str, text: str):
    """One axis value in the type of its field: whole numbers, numbers, true/false, none (the field's
    default, where it has one), names; model and planner options as JSON where they parse."""
    if field.startswith((MODEL_PREFIX, PLANNER_PREFIX)):
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return text
    setting = declared(RunConfig)[field]
    if text.lower() == "none" and setting.optional:
        return None
    kind = setting.kind
    try:
        if kind is bool:
            return {"true": True, "false": False}[text.lower()]
        if kind is int:
            return int(text)
        if kind is float:
            value = float(text)
            if value != value or abs(value) == float("inf"):
                raise ValueError(text)
            return value
    except (KeyError, ValueError):
        expected = {bool: "true or false", int: "a whole number", float: "a finite number"}[kind]
        none = " or none" if setting.optional else ""
        raise ConfigError(f"--vary {field}: {text!r} is not {expected}{none}") from None
    return text


@dataclass(frozen=True)
class StudyConfig:
    """A study: axes crossed, over seeds, on a base run config."""

    axes: tuple[Axis, ...] = ()  # what varies (none: the base over seeds)
    # the seeds each combination flies; a count N stands for base.seed .. base.seed + N - 1 (and is
    # replaced by that tuple on construction)
    seeds: tuple[int, ...] | int = tuple(REPORT_SEEDS)
    base: RunConfig = dataclasses.field(default_factory=lambda: RunConfig(video=False))  # the fixed rest
    fixed: tuple[str, ...] = ()  # fields (and model./planner. options) given explicitly: never axes
    # fixed model options, each given to the models of the study that have it (None: the base's own)
    model_options: tuple[tuple[str, object], ...] | None = None
    # fixed policy options, each given to the policies of the study that have it (None: the base's own)
    policy_options: tuple[tuple[str, object], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", self._seed_tuple())
        fields = [a.field for a in self.axes]
        for field in fields:
            if fields.count(field) > 1:
                raise ConfigError(f"--vary {field} is given twice: give each axis once, with all its values")
        defaults = RunConfig()
        for field in fields:
            if field in self.fixed or self._fixed_in_base(field, defaults):
                flag = _flag(field)
                raise ConfigError(
                    f"--vary {field} and {flag} both set {field}: make it an axis or a fixed flag, not both"
                )
        self._check_options()

    def _seed_tuple(self) -> tuple[int, ...]:
        """The seeds as a tuple (a count from base.seed expanded); raises ConfigError."""
        seeds = self.seeds
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                raise ConfigError(f"--seeds must be >= 1, got {seeds!r}")
            if self.base.seed + seeds - 1 > MAX_SEED:
                raise ConfigError(f"--seed {self.base.seed} + --seeds {seeds} runs past seed {MAX_SEED}")
            return tuple(range(self.base.seed, self.base.seed + seeds))
        if not isinstance(seeds, tuple | list) or not seeds:
            raise ConfigError(f"--seeds must be a count >= 1 or a list of seeds, got {seeds!r}")
        for seed in seeds:
            check_seed(seed, "--seeds")
        repeated = sorted(seed for seed, n in Counter(seeds).items() if n > 1)
        if repeated:
            raise ConfigError(f"--seeds: seed {repeated[0]} is given twice")
        return tuple(seeds)

    @property
    def fixed_model_options(self) -> tuple[tuple[str, object], ...]:
        """The model options every cell starts from (each model takes those it has)."""
        return self.base.model_options if self.model_options is None else self.model_options

    @property
    def fixed_policy_options(self) -> tuple[tuple[str, object], ...]:
        """The policy options every policy cell starts from (each policy takes those it has)."""
        return self.base.policy_options if self.policy_options is None else self.policy_options

    def _fixed_in_base(self, field: str, defaults: RunConfig) -> bool:
        if field.startswith(MODEL_PREFIX):
            return field[len(MODEL_PREFIX) :] in dict(self.fixed_model_options)
        if field.startswith(PLANNER_PREFIX):
            return field[len(PLANNER_PREFIX) :] in dict(self.base.planner_options)
        value = getattr(self.base, field)  # the base may hold the default or one of the axis's own values
        return field != "video" and value != getattr(defaults, field) and value not in self.values(field)

    def _check_options(self) -> None:
        from mjlearn.mpc.planners.base import PlannerConfig
        from mjlearn.policies import TRAINERS, policy_fields

        policies = [c for c in self.values("controller") if c in TRAINERS]
        for key, _ in self.fixed_policy_options:
            if not any(key in policy_fields(c) for c in policies):
                raise ConfigError(
                    f"--policy-option {key}: no policy in this study ({', '.join(policies) or 'none'}) has it"
                )
        models = [m for m in self.values("model") if not is_oracle(m)]
        for key, _ in self.fixed_model_options:
            if not any(key in _model_fields(m) for m in models):
                known = "; ".join(f"{m}: {', '.join(sorted(_model_fields(m)))}" for m in models)
                raise ConfigError(
                    f"--model-option {key}: no model in this study has it (options of {known or 'none'})"
                )
        for axis in self.axes:
            key = axis.field.partition(".")[2]
            if axis.field.startswith(MODEL_PREFIX) and not any(key in _model_fields(m) for m in models):
                known = sorted({k for m in models for k in _model_fields(m)})
                raise ConfigError(
                    f"--vary {axis.field}: no model in this study ({', '.join(models) or 'none'}) has "
                    f"option {key!r}: expected one of {', '.join(known)}"
                )
            if axis.field.startswith(PLANNER_PREFIX):
                fields = [f.name for f in dataclasses.fields(PlannerConfig)]
                if key not in fields:
                    raise UnknownNameError("planner option", key, fields)

    def values(self, field: str) -> tuple:
        """The values a field takes in this study (the base's, when it is not an axis)."""
        axis = next((a for a in self.axes if a.field == field), None)
        return axis.values if axis else (getattr(self.base, field),)


def _flag(field: str) -> str:
    if field.startswith(MODEL_PREFIX):
        return f"--model-option {field[len(MODEL_PREFIX) :]}=..."
    if field.startswith(PLANNER_PREFIX):
        return f"--planner-option {field[len(PLANNER_PREFIX) :]}=..."
    return f"--{field.replace('_', '-')}"


def _model_fields(model: str) -> set[str]:
    from mjlearn.models import MODELS

    return {f.name for f in dataclasses.fields(MODELS[model].Config)} if model in MODELS else set()


@dataclass(frozen=True)
class StudyCell:
    """One cell of a study: the combination it belongs to, its seed and what it runs."""

    name: str  # folder under OUT/cells, unique in the study
    axes: tuple[tuple[str, object], ...]  # (axis, value) for each axis the cell depends on
    seed: int
    config: RunConfig  # validated and resolved

    @property
    def cell(self) -> Cell:
        return Cell(self.name, self.config)


def cells(study: StudyConfig) -> list[StudyCell]:
    """Every cell of the study, in axis order with seeds innermost; each valid (its config checked)
    and unique (a cell that several combinations share is listed once). Raises ConfigError."""
    out: dict[str, StudyCell] = {}
    fields = [a.field for a in study.axes]
    for values in itertools.product(*(a.values for a in study.axes)):
        for seed in study.seeds:
            cell = _cell(study, dict(zip(fields, values)), seed)
            known = out.get(cell.name)
            if known is not None and known.config != cell.config:
                raise ConfigError(
                    f"two different cells would both be named {cell.name!r}: rename a robot file"
                )
            out.setdefault(cell.name, cell)
    return list(out.values())


def _cell(study: StudyConfig, combination: dict, seed: int) -> StudyCell:
    base = study.base
    plain = {k: v for k, v in combination.items() if "." not in k}
    model = plain.get("model", base.model)
    applies = dict(combination)
    # a fixed --model-option goes to the models that have it (one that none has stays, and is refused)
    anywhere = set().union(*(_model_fields(m) for m in study.values("model")))
    model_options = {
        k: v for k, v in study.fixed_model_options if k in _model_fields(model) or k not in anywhere
    }
    planner_options = dict(base.planner_options)
    for field, value in combination.items():
        key = field.partition(".")[2]
        if field.startswith(MODEL_PREFIX):
            if key in _model_fields(model):
                model_options[key] = value
            else:
                del applies[field]
        elif field.startswith(PLANNER_PREFIX):
            planner_options[key] = value
    changes = {
        **plain,
        "seed": seed,
        "model_options": tuple(model_options.items()),
        "planner_options": tuple(planner_options.items()),
        "sim_threads": plain.get("sim_threads", base.sim_threads or 1),  # one core per cell, as torch
    }
    controller = plain.get("controller", base.controller)
    changes["policy_options"] = _policy_options(controller, study.fixed_policy_options)
    if controller in PLANNER_FREE and "planner" in applies:  # nothing to plan: one cell per seed
        changes["planner"] = applies["planner"] = study.values("planner")[0]
    if is_oracle(model):
        # the base's value of each field the oracle ignores (an axis is never fixed in the base)
        changes.update({name: getattr(base, name) for name in ORACLE_IGNORES})
        changes.update(obs="full", iterations=0, model_options=())  # no model to refit
        applies = {k: v for k, v in applies.items() if k not in ORACLE_IGNORES}
        if controller in POLICY_CONTROLLERS:  # a policy is trained on a learned model: the oracle flies MPC
            changes.update(controller="mpc", policy_options=())
            applies.pop("controller", None)
    # __post_init__ checks every value; resolved, so that the grid's resume hash covers what will run
    config = dataclasses.replace(base, **changes).resolve()
    return StudyCell(_name(config, applies, seed), tuple(applies.items()), seed, config)


def _policy_options(controller: str, options: tuple[tuple[str, object], ...]) -> tuple:
    """The fixed policy options that `controller`'s policy has (none for a controller without one)."""
    from mjlearn.policies import TRAINERS, policy_fields

    if controller not in TRAINERS:
        return ()
    return tuple((k, v) for k, v in options if k in policy_fields(controller))


def _name(config: RunConfig, applies: dict, seed: int) -> str:
    parts = [Path(config.robot).stem, config.model, config.planner]
    if "controller" in applies and config.controller != "mpc":  # MPC cells keep compare's names
        parts.append(config.controller)
    parts += [
        f"{field}={_text(value)}"
        for field, value in applies.items()
        if field not in (*NAMED_AXES, "controller")
    ]
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", "-".join([*parts, f"seed{seed}"]))


def _text(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)
