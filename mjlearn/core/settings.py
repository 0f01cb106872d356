"""Settings declared once: a config dataclass's field carries its flag's help, spelling and bounds.

A field is declared `name: TYPE = setting(DEFAULT, "help", low=1, ...)`. Its type annotation says
how the flag parses (int, float, str; a Literal gives the choices; a bool is a `--X/--no-X` pair; a
`tuple[tuple[str, object], ...]` is a repeatable `--FLAG KEY=VALUE`), its `Setting` (the field's
metadata) the rest. From the fields, `mjlearn.cli.args.add_setting_flags` generates the flags and
`settings_from_args` reads them back; a verb's `--config FILE.toml` keys are those flags' long names
(`cli.args.config_keys`), and `--print-config` is the config's own record. `check_settings(config)`,
called from the config's `__post_init__`, checks each value against its declared bounds (the upper
bounds of counts are `core.budgets.SIZE_LIMITS`, shared by every config). So a new setting is one
field: flag, TOML key, `--print-config`, validation and `mjlearn study --vary` all follow from it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass

from mjlearn.errors import ConfigError, check_seed

_KEY = "mjlearn.setting"  # the metadata key under which a field keeps its Setting


@dataclass(frozen=True)
class Setting:
    """What a config field's flag and check need beyond its type and default."""

    help: str | None = None  # the flag's help (argparse's %(default)s works); None: none shown
    flag: str | None = None  # the long flag without dashes; default: the field's name with dashes
    metavar: str | None = None  # the flag's value in --help; default: argparse's (the dest upper-cased)
    low: float | None = None  # the smallest value allowed (a number; a None value is never checked)
    above: float | None = None  # a float must exceed this (seconds > 0)
    seed: bool = False  # a seed: a whole number numpy accepts after mjlearn's offsets

    def __post_init__(self) -> None:
        if self.low is not None and self.above is not None:
            raise ValueError("a setting has one lower bound: low (inclusive) or above (exclusive)")

    def check(self, name: str, kind: type, value: object) -> None:
        """Raise ConfigError unless `value` (a field of type `kind`, None skipped) is within bounds."""
        if value is None:
            return
        if self.seed:
            check_seed(value, name)
        elif kind is int and self.low is not None:
            if not isinstance(value, int) or isinstance(value, bool) or value < self.low:
                raise ConfigError(f"{name} must be a whole number >= {self.low:g}, got {value!r}")
        elif kind is float and (self.low is not None or self.above is not None):
            bound = self.low if self.above is None else self.above
            number = isinstance(value, int | float) and not isinstance(value, bool)
            finite = number and value == value and abs(value) != float("inf")
            if not (finite and (value > bound if self.above is not None else value >= bound)):
                sign = ">=" if self.above is None else ">"
                raise ConfigError(f"{name} must be a finite number {sign} {bound:g}, got {value!r}")


def setting(default: object = None, help: str | None = None, **spec) -> dataclasses.Field:
    """A dataclass field with `default` and a Setting(help, **spec) in its metadata."""
    return dataclasses.field(default=default, metadata={_KEY: Setting(help, **spec)})


@dataclass(frozen=True)
class Declared:
    """One declared setting of a config class: its field, the type its values take and its Setting."""

    name: str
    kind: type  # int, float, str, bool or tuple (KEY=VALUE options); None stripped from an Optional
    optional: bool  # None is a value (the field's default resolved later)
    choices: tuple | None  # a Literal's values
    default: object
    spec: Setting

    @property
    def flag(self) -> str:
        return self.spec.flag or self.name.replace("_", "-")


def declared(config_class: type) -> dict[str, Declared]:
    """The settings of a config dataclass, in field order, by field name."""
    hints = typing.get_type_hints(config_class)
    found = {}
    for field in dataclasses.fields(config_class):
        spec = field.metadata.get(_KEY)
        if spec is not None:
            found[field.name] = _declare(field, hints[field.name], spec)
    return found


def _declare(field: dataclasses.Field, hint: object, spec: Setting) -> Declared:
    """A field's Setting with its annotation unpacked (Optional, Literal, the options tuple)."""
    union = typing.get_origin(hint) in (typing.Union, types.UnionType)
    kinds = [k for k in typing.get_args(hint) if k is not type(None)] if union else [hint]
    if len(kinds) != 1:
        raise TypeError(f"setting {field.name}: one type (or it and None), got {hint}")
    kind, choices = kinds[0], None
    if typing.get_origin(kind) is typing.Literal:
        choices = typing.get_args(kind)
        kind = type(choices[0])
    elif typing.get_origin(kind) is tuple:
        kind = tuple
    return Declared(field.name, kind, union, choices, field.default, spec)


def check_settings(config: object) -> None:
    """Raise ConfigError for the first declared setting of `config` outside its bounds."""
    for name, item in declared(type(config)).items():
        item.spec.check(name, item.kind, getattr(config, name))
