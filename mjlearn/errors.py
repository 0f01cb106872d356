"""Errors that say what was wrong and what was expected.

Every error the project raises for bad input derives from `MjlearnError`, so the CLI can print it in
one line and exit non-zero, while genuine bugs still show a traceback. Each class carries the exit
code the CLI ends with (docs/errors.md): 2 bad input, 3 bad file, 4 the machine (environment or I/O).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

# The CLI's exit codes (docs/errors.md).
EXIT_FAILED = 1  # the flight or experiment ran and failed
EXIT_BAD_INPUT = 2  # a name, value, flag or output path that cannot work
EXIT_BAD_FILE = 3  # an input file (dataset, model) that is missing, corrupt, hostile or for another robot
EXIT_ENVIRONMENT = 4  # the machine: a missing program, no GL, no GPU, a full disk, a read-only path
EXIT_INTERNAL = 70  # a bug in mjlearn (its traceback is shown)
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT)


class MjlearnError(Exception):
    """Base class for errors caused by bad input, bad files or bad configuration."""

    exit_code = EXIT_BAD_INPUT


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

    exit_code = EXIT_BAD_FILE


class LogFileError(DatasetError):
    """A real flight log (mjlearn import) that is not of its format, lacks a column or holds bad rows."""


class ModelFileError(MjlearnError):
    """A saved model that is missing, corrupt, of another version or for another robot/observation set."""

    exit_code = EXIT_BAD_FILE


class EnvironmentIOError(MjlearnError):
    """The machine, not the input: a missing program (ffmpeg), no GL, a full disk, a read-only or
    forbidden path."""

    exit_code = EXIT_ENVIRONMENT


class OutputPathError(ConfigError):
    """An output path that names something other than a regular file or a folder (a device, a FIFO,
    a symlink), or a folder where a file is expected (and the reverse)."""


class PolicyFileError(MjlearnError):
    """A saved policy that is missing, corrupt, of another version, or for another robot, MJCF or
    observation set."""

    exit_code = EXIT_BAD_FILE


class DeviceError(EnvironmentIOError):
    """A compute device that was asked for but is not available."""


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise ConfigError unless `value` is a finite number > 0 (or >= 0)."""
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, (int, float)) and value == value and abs(value) != float("inf") and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be a finite number {bound}, got {value!r}")


def check_steps(name: str, value: int, lowest: int = 0) -> int:
    """Raise ConfigError unless `value` is a whole number of control steps >= `lowest`; return it."""
    if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
        raise ConfigError(f"{name} must be a whole number of control steps >= {lowest}, got {value!r}")
    return value


MAX_SEED = 2**31 - 1  # seeds feed numpy's RandomState (< 2**32) after offsets of up to 10**4


def check_seed(value: int, name: str = "seed") -> int:
    """Raise ConfigError unless `value` is a whole number in [0, MAX_SEED]; return it."""
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_SEED:
        raise ConfigError(f"{name} must be a whole number in [0, {MAX_SEED}], got {value!r}")
    return value
