"""Errors that say what was wrong and what was expected.

Every error the project raises for bad input derives from `MjlearnError`, so the CLI can print it in
one line and exit non-zero, while genuine bugs still show a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class MjlearnError(Exception):
    """Base class for errors caused by bad input, bad files or bad configuration."""

    exit_code = 2


class UnknownNameError(MjlearnError, KeyError):
    """A robot, task, controller, model, planner or objective name that is not registered."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        known = sorted(known)
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        super().__init__(f"unknown {kind} {name!r}: expected one of {', '.join(known)}{hint}")
        self.kind, self.name, self.known = kind, name, known

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class RobotSpecError(MjlearnError):
    """An MJCF file that does not parse or lacks what a robot needs."""


class ConfigError(MjlearnError, ValueError):
    """A configuration value out of range or of the wrong kind."""


class ActionError(MjlearnError, ValueError):
    """An action of the wrong shape, or NaN/inf, refused before it reaches MuJoCo."""


class DatasetError(MjlearnError):
    """A dataset file that is missing, truncated, corrupt, of another version or for another robot."""

    exit_code = 3


class ModelFileError(MjlearnError):
    """A saved model that is missing, corrupt, of another version or for another robot/observation set."""

    exit_code = 3


class PolicyFileError(MjlearnError):
    """A saved policy that is missing, corrupt, of another version, or for another robot, MJCF or
    observation set."""

    exit_code = 3


class DeviceError(MjlearnError):
    """A compute device that was asked for but is not available."""


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise ConfigError unless `value` is a finite number > 0 (or >= 0)."""
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, (int, float)) and value == value and abs(value) != float("inf") and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be a finite number {bound}, got {value!r}")


MAX_SEED = 2**31 - 1  # seeds feed numpy's RandomState (< 2**32) after offsets of up to 10**4


def check_seed(value: int, name: str = "seed") -> int:
    """Raise ConfigError unless `value` is a whole number in [0, MAX_SEED]; return it."""
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_SEED:
        raise ConfigError(f"{name} must be a whole number in [0, {MAX_SEED}], got {value!r}")
    return value
