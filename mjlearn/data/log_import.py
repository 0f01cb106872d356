"""What every real-log importer shares: its options, and the report of what it found.

An importer turns a log file into a `Dataset` plus an `ImportReport`: how many rows it used and why it
dropped the others, the control period it found (median and spread) and any notes (constant columns
dropped, sign conventions that look wrong). The report is also stored in the dataset's metadata.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, get_args

from mjlearn.errors import ConfigError
from mjlearn.robots.state import IMU_NAMES

AccelUnits = Literal["g", "m/s2"]
ACCEL_UNITS: tuple[str, ...] = get_args(AccelUnits)
BadRows = Literal["skip", "error"]
BAD_ROWS: tuple[str, ...] = get_args(BadRows)
STANDARD_GRAVITY = 9.80665  # m/s^2 per g


@dataclass(frozen=True)
class ImportOptions:
    """How to read a log; None means the format's default (and, for dt, the log's timestamps)."""

    robot: str = "crazyflie"  # the robot the log is of (a name in models_xml/)
    dt: float | None = None  # control period in seconds (default: the median of the log's timestamps)
    accel_units: AccelUnits | None = None  # the log's accelerometer unit (default: the format's)
    negate: tuple[str, ...] | None = None  # variables whose sign is flipped on import (default: the format's)
    action_range: tuple[float, float] | None = None  # declared action range (default: the robot's PWM range)
    bad_rows: BadRows = "skip"  # rows with empty/NaN cells: skip and count them, or refuse the file

    def __post_init__(self) -> None:
        if self.dt is not None and not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt)):
            raise ConfigError(f"--dt must be a finite number of seconds > 0, got {self.dt!r}")
        if self.dt is not None and self.dt <= 0:
            raise ConfigError(f"--dt must be a finite number of seconds > 0, got {self.dt!r}")
        if self.accel_units is not None and self.accel_units not in ACCEL_UNITS:
            raise ConfigError(
                f"--accel-units must be one of {', '.join(ACCEL_UNITS)}, got {self.accel_units!r}"
            )
        if self.bad_rows not in BAD_ROWS:
            raise ConfigError(f"--on-bad-row must be one of {', '.join(BAD_ROWS)}, got {self.bad_rows!r}")
        unknown = [n for n in self.negate or () if n not in IMU_NAMES]
        if unknown:
            raise ConfigError(
                f"--negate names unknown variable(s) {unknown}: expected some of {list(IMU_NAMES)}"
            )
        if self.action_range is not None:
            low, high = self.action_range
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ConfigError(
                    f"--action-range must be LOW,HIGH with LOW < HIGH, got {self.action_range!r}"
                )

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class ImportReport:
    """What an import found; `summary()` is the one line `mjlearn import` prints."""

    file: str  # the log's file name
    format: str  # its format
    robot: str
    rows: int  # data rows in the file
    rows_dropped: dict[str, int]  # reason -> rows not imported
    flights: int
    episodes: int
    transitions: int
    seconds: float  # the time the transitions cover, on the ground or in flight
    control_dt: float  # seconds per control step recorded in the dataset
    dt_source: str  # "timestamps" or "--dt"
    dt_spread: dict[str, float] = field(default_factory=dict)  # the log's step durations (s): quantiles
    long_steps: int = 0  # steps longer than 1.5 control periods (a dropped sample in between)
    episode_ends: dict[str, int] = field(default_factory=dict)  # why episodes ended -> count
    columns_dropped: dict[str, str] = field(default_factory=dict)  # variable or channel -> why
    checks: dict = field(default_factory=dict)  # consistency checks of the log (format-specific)
    notes: tuple[str, ...] = ()  # what a user should know (one line each)
    airborne_seconds: float | None = None  # of `seconds`, those the log marks as in flight (None: unmarked)

    def summary(self) -> str:
        dropped = sum(self.rows_dropped.values())
        why = ", ".join(f"{n} {reason}" for reason, n in self.rows_dropped.items() if n)
        spread = self.dt_spread
        period = f"control period {1e3 * self.control_dt:.1f} ms ({self.dt_source}"
        if spread:
            period += (
                f"; steps median {1e3 * spread['median']:.1f} ms, 5-95 % "
                f"{1e3 * spread['p5']:.1f}-{1e3 * spread['p95']:.1f} ms, {self.long_steps} longer than 1.5x"
            )
        return (
            f"{self.file} ({self.format}, {self.robot}): {self.flights} flights, {self.episodes} episodes, "
            f"{self.transitions} transitions, {self.seconds:.4g} s logged"
            + ("" if self.airborne_seconds is None else f" ({self.airborne_seconds:.4g} s of it airborne)")
            + f"; {period}); "
            f"{dropped} of {self.rows} rows dropped" + (f" ({why})" if dropped else "")
        )

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
