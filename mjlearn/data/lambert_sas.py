"""The `lambert-sas` log format: one "state, action, state" row per control step (Lambert et al.).

Read from the files themselves (the shared Crazyflie 2.0 log, RA-L 2019, and the Ionocraft's):
- the first, unnamed column is a row index; a jump in it marks trimmed rows, so the row before a
  jump does not chain into the row after it;
- `<var>_0tx` is the state at step t, `m<i>pwm_0tu` the motor commands applied at t, `<var>_1fx`
  the state at t + 1, `<var>_0dx` a logged change; `<var>_{1,2,3}tx` and `m<i>pwm_{1,2,3}tu` a
  history the authors fed their networks (mjlearn takes history from the episodes themselves);
- `omegax omegay omegaz` gyro (deg/s), `roll pitch yaw` (deg, the onboard estimator),
  `linax linay linaz` accelerometer (m/s^2 on the Crazyflie, gravity included; the header spells the
  current z column `linyz_`); `timesteps` the duration of the row's step (ms; it equals the next
  row's `flight times` minus this row's), `flight times` ms since the flight began (it falls back at
  each new flight), `vbat` battery voltage (mV); `objective vals` and `term` are bookkeeping.
  Rows before a flight's clock reaches zero are the robot on the ground spinning its motors up (in
  the shared log: thrust 14-69 % of its weight, az 9.8 m/s^2, gyro still): the `airborne` channel
  is 0 there and 1 from the clock's zero on.

`_1fx` defines the next state, not `_0tx + _0dx`: inside every continuous run of the shared log
`_1fx` equals the next row's `_0tx` exactly (2588 of 2588 rows), so the episodes chain; `_0dx`
disagrees with `_1fx - _0tx` in 554 of 2802 rows, mostly where the step is long (it is ~0.6 of the
`_1fx` change there, as if taken to a sample the log dropped). The importer records how often they
disagree.

The airframes this format has logged (`AIRFRAMES`), each naming the MJCF file it applies to (and that
file's realistic variant and calibrated twin, `pwm.airframe`), with its motors' PWM map and its
firmware's sign conventions:
- crazyflie.xml (Crazyflie 2.0). Thrust: J. Förster, "System Identification of the Crazyflie 2.0 Nano
  Quadrocopter", BSc thesis, ETH Zurich (IDSC), 2015: a2 = 2.130295e-11, a1 = 1.032633e-6,
  a0 = 5.484560e-4, p the 16-bit command 0..65535. Checked against Bitcraze's own thrust-stand table
  (their "PWM to thrust" page, 2015, 3.7-4.0 V): the map gives 23.4 g for the whole robot at 50 %
  against 24.4 g measured, and 58.9 g at 93.75 % against the 57 g measured maximum. At 65535 it gives
  0.160 N per motor, above the MJCF's actuator limit of 0.149 N (cf2x's kf * max_rpm^2). Motors: M1
  front right, M2 back right, M3 back left, M4 front left (Bitcraze's layout); the signs of the roll,
  pitch and yaw accelerations each motor causes in the shared real log agree (docs/real-data.md), and
  M1 / M3 turn the body clockwise seen from above (negative yaw torque). The firmware logs pitch with
  the opposite sign of a right-handed body frame (its pitch angle falls while the y gyro reads
  positive), so pitch is negated.
- ionocraft.xml (the Ionocraft, Drew, Lambert, Pister et al., RA-L 2018). Commands 0..3000: the
  range of the shared-format Ionocraft log (ex_data/SAS/iono.csv of natolambert/dynamicslearn) and of
  the PID configuration beside it (min_pwm 0, max_pwm 3000, equilibrium 1500). Motors m1..m4 are
  the thrusters 1..4 of the seed paper's eq. (6), as the MJCF numbers them: 1 at (-l, -l), 2 at
  (-l, +l), 3 at (+l, +l), 4 at (+l, -l). Thrust: no map is published. The nominal map is an assumed
  shape, not a measurement: f(p) = F (x^2 + x) / 2 with x = p / 3000 and F = 0.25 mN (the MJCF's
  force limit, the seed paper's "approximately 0.25 mN"), so that 0 gives no thrust, 3000 the full
  force, and the quadratic term (which calibrate's curvature bends; EHD thrust grows faster than
  linearly with the drive: current rises about quadratically with voltage above onset) carries half
  of it. Only a calibrated twin's per-thruster scale and curvature make it the robot's. Axes: the
  accelerometer is logged in g with z reading about -1 g at rest (z down where mjlearn's reads +g),
  so az is negated and the accelerometer's default unit is g; the angles and x, y are taken as
  logged (the log's gyro columns are all zero, so no angle rate can be checked against a gyro as on
  the Crazyflie). The log has no timestamps: give the control period with --dt.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjlearn.data.csvlog import CsvTable, read_csv
from mjlearn.data.dataset import Dataset
from mjlearn.data.log_import import ACCEL_UNITS as LOG_ACCEL_UNITS
from mjlearn.data.log_import import STANDARD_GRAVITY, ImportOptions, ImportReport
from mjlearn.data.meta import DatasetMeta
from mjlearn.errors import ConfigError, LogFileError, UnknownNameError
from mjlearn.robots import load_robot
from mjlearn.robots.digest import RobotIdentity
from mjlearn.robots.pwm import PwmMap, airframe, motor_order
from mjlearn.robots.state import wrap_angle

FORMAT = "lambert-sas"
WHAT = "a lambert-sas log (columns <var>_0tx, m<i>pwm_0tu, <var>_1fx)"
# log variable -> mjlearn variable, and its quantity (which sets its unit conversion)
VARIABLES = (
    ("omegax", "gx", "rate"),
    ("omegay", "gy", "rate"),
    ("omegaz", "gz", "rate"),
    ("roll", "roll", "angle"),
    ("pitch", "pitch", "angle"),
    ("yaw", "yaw", "angle"),
    ("linax", "ax", "accel"),
    ("linay", "ay", "accel"),
    ("linaz", "az", "accel"),
)
UNITS = {"rate": "rad/s", "angle": "rad", "accel": "m/s^2"}
ALIASES = {"linaz_0tx": "linyz_0tx", "linaz_0dx": "linyz_0dx"}  # the header's spelling of the z column
ACTIONS = tuple(f"m{i}pwm_0tu" for i in range(1, 5))
ACTION_NAMES = ("u1", "u2", "u3", "u4")
NAMES = tuple(v[1] for v in VARIABLES)  # the mjlearn variables, in the order of VARIABLES
INDEX, STEP_MS, FLIGHT_MS, VBAT_MV = "", "timesteps", "flight times", "vbat"
ACCEL_UNITS = "m/s2"
LONG_STEP = 1.5  # a step longer than this many control periods is counted as long
_CHAIN_TOLERANCE = 1e-6  # relative: _1fx of a row and _0tx of the next are the same logged numbers
EMPTY_CELLS = "with empty or non-numeric cells"  # the reasons a row is dropped (ImportReport.rows_dropped)
OUT_OF_RANGE = "with values not finite in mjlearn's units"


@dataclass(frozen=True)
class LogAirframe:
    """What this format's log of one airframe means: its motors' PWM map and its firmware's signs."""

    file: str  # the MJCF file it applies to (models_xml/), with its _real and _twin variants
    pwm: PwmMap
    negate: tuple[str, ...] = ()  # variables the firmware logs with the opposite sign
    accel_units: str = ACCEL_UNITS  # the unit its accelerometer columns are logged in

    def __post_init__(self) -> None:
        if Path(self.file).stem != self.pwm.robot:
            raise ValueError(f"{self.file}: its PWM map is the {self.pwm.robot}'s")
        if self.accel_units not in LOG_ACCEL_UNITS:
            raise ValueError(
                f"{self.file}: accel_units must be one of {LOG_ACCEL_UNITS}, got {self.accel_units!r}"
            )


IONOCRAFT_FORCE = 2.5e-4  # N: the Ionocraft MJCF's thruster limit, its assumed map's full-command thrust
AIRFRAMES = (  # the module docstring gives each one's sources
    LogAirframe(
        "crazyflie.xml",
        PwmMap(
            robot="crazyflie",
            low=0.0,
            high=65535.0,
            motor_xy=((1, -1), (-1, -1), (-1, 1), (1, 1)),
            thrust=(2.130295e-11, 1.032633e-6, 5.484560e-4),
            source="Förster 2015, System Identification of the Crazyflie 2.0 Nano Quadrocopter (ETH Zurich)",
        ),
        negate=("pitch",),
    ),
    LogAirframe(
        "ionocraft.xml",
        PwmMap(
            robot="ionocraft",
            low=0.0,
            high=3000.0,
            motor_xy=((-1, -1), (-1, 1), (1, 1), (1, -1)),
            thrust=(IONOCRAFT_FORCE / (2 * 3000.0**2), IONOCRAFT_FORCE / (2 * 3000.0), 0.0),
            source="assumed (none is published): F (x^2 + x) / 2, x = p / 3000, F = 0.25 mN; a twin's "
            "calibrated scale and curvature make it the robot's",
        ),
        negate=("az",),
        accel_units="g",
    ),
)


def log_airframe(robot: str) -> LogAirframe | None:
    """The airframe description whose file `robot` (a name or a file stem) is, or its variant's."""
    return next((a for a in AIRFRAMES if Path(a.file).stem == airframe(robot)), None)


def pwm_map(robot: str) -> PwmMap:
    """The PWM map of `robot`'s airframe (UnknownNameError for a robot without one)."""
    known = log_airframe(robot)
    if known is None:
        raise UnknownNameError("robot with a known PWM range", robot, [Path(a.file).stem for a in AIRFRAMES])
    return known.pwm


def pwm_motor_order(robot: str, rotor_xy: list[tuple[int, int]]) -> list[int]:
    """The actuator each of `robot`'s logged motors drives (ConfigError where none can be said)."""
    return motor_order(pwm_map(robot), rotor_xy)


def import_lambert_sas(path, options: ImportOptions) -> tuple[Dataset, ImportReport]:
    """Read a lambert-sas log into a Dataset (see the module docstring and docs/real-data.md).

    Raises LogFileError for a file that is not this format, lacks a column, has bad cells (with
    `bad_rows="error"`), time going backwards inside a run, or actions outside the declared range;
    ConfigError for options the log cannot honour (no timestamps and no --dt, say).
    """
    robot = load_robot(options.robot).name
    table = read_csv(path, WHAT, functools.partial(_check_header, Path(path).name))
    columns = _columns(table)
    action_range = _action_range(options, robot)
    if not table.has(STEP_MS) and options.dt is None:
        raise ConfigError(
            f"{table.path.name} has no {STEP_MS!r} column: give the control period with --dt SECONDS"
        )
    units = _Units.of(options, robot)
    used = [INDEX, *columns["x0"], *columns["x1"], *ACTIONS]
    used += [c for c in (STEP_MS, FLIGHT_MS, VBAT_MV) if table.has(c)]
    log, rows_dropped = _read_rows(table, columns, used, units.factor, options.bad_rows)
    _check_actions(log.actions, log.lines, *action_range, table.path.name)
    _check_steps(log, table.path.name)
    runs = _episode_runs(log, table.path.name)
    x0, x1 = units.convert(log.x0), units.convert(log.x1)
    dropped: dict[str, str] = {}
    kept = _varying_variables(x0, x1, dropped, table.path.name)
    channels = _channels(table, log, dropped)
    timing = _timing(options, log)
    episodes, episode_channels = _episodes(runs, x0[:, kept], x1[:, kept], log.actions, channels.values)
    checks = _checks(table, log.rows, columns, x0, x1, units.factor, log.step_s, NAMES, dropped)
    ignored = [n for n in table.names if n not in used and n not in columns["dx"]]
    notes = _notes(dropped, checks.pop("notes"), timing, ignored)
    report = ImportReport(
        file=table.path.name,
        format=FORMAT,
        robot=robot,
        rows=int(table.values.shape[0]),
        rows_dropped=rows_dropped,
        flights=int(runs.flight_of_run[-1]) + 1,
        episodes=len(episodes),
        transitions=int(log.rows.size),
        seconds=timing.seconds,
        airborne_seconds=timing.airborne_seconds,
        control_dt=timing.control_dt,
        dt_source=timing.source,
        dt_spread=timing.spread,
        long_steps=timing.long_steps,
        episode_ends={r: runs.ends.count(r) for r in dict.fromkeys(runs.ends)},
        columns_dropped=dropped,
        checks={**checks, "ignored_columns": ignored},
        notes=notes,
    )
    meta = _meta(robot, table, options, units, kept, action_range, channels, runs, report)
    return Dataset.from_episodes(episodes, meta, channels=episode_channels), report


@dataclass(frozen=True)
class _Rows:
    """A log's usable rows, read out of its table in the log's own units."""

    rows: np.ndarray  # which table rows these are
    lines: np.ndarray  # their lines in the file (for messages)
    index: np.ndarray  # the log's own row index (a jump marks trimmed rows)
    x0: np.ndarray  # (rows, variables) the state at t
    x1: np.ndarray  # (rows, variables) the state at t + 1
    actions: np.ndarray  # (rows, 4) motor commands
    step_s: np.ndarray | None  # each row's step duration (s); None where the log has none
    flight_ms: np.ndarray | None  # the flight clock; None where the log has none


@dataclass(frozen=True)
class _Runs:
    """A log's episodes: runs of rows [start, stop) that chain, why each ended, and its flight."""

    starts: np.ndarray
    stops: np.ndarray
    ends: list[str]
    flight_of_run: np.ndarray


@dataclass(frozen=True)
class _Units:
    """How the log's variables become mjlearn's: degrees to radians, the accelerometer to m/s^2, and
    the signs the airframe's firmware flips (the options override the airframe's defaults)."""

    accel_units: str
    negate: tuple[str, ...]

    @classmethod
    def of(cls, options: ImportOptions, robot: str) -> _Units:
        known = log_airframe(robot)
        negate = (known.negate if known else ()) if options.negate is None else options.negate
        return cls(options.accel_units or (known.accel_units if known else ACCEL_UNITS), tuple(negate))

    @property
    def factor(self) -> np.ndarray:
        """(variables,) what each log variable is multiplied by."""
        factor = np.array([_factor(kind, self.accel_units) for _, _, kind in VARIABLES])
        return factor * np.where(np.isin(NAMES, self.negate), -1.0, 1.0)

    def convert(self, x: np.ndarray) -> np.ndarray:
        """Log readings in mjlearn's units, angles wrapped (finite: rows that would not be are bad rows)."""
        x = x * self.factor
        angles = np.array([kind == "angle" for _, _, kind in VARIABLES])
        x[:, angles] = wrap_angle(x[:, angles])
        return x


@dataclass(frozen=True)
class _Channels:
    """The per-row inputs beyond the state (dt, vbat, airborne) that vary, with their units."""

    values: np.ndarray  # (rows, channels)
    names: tuple[str, ...]
    units: tuple[str, ...]


@dataclass(frozen=True)
class _Timing:
    """The control period (from --dt or the timestamps) and how the logged steps spread around it."""

    control_dt: float
    source: str  # "--dt" or "timestamps"
    spread: dict[str, float]  # quantiles of the logged step durations (s); {} without step times
    long_steps: int  # steps longer than LONG_STEP control periods
    seconds: float  # the time the transitions cover
    airborne_seconds: float | None  # of it, the time the flight clock marks in flight (None: no clock)


def _check_header(name: str, names: tuple[str, ...]) -> None:
    """Refuse file `name` by its header `names` when it is not this format, before its rows are read."""
    if not any(n.endswith("_0tx") for n in names):
        raise LogFileError(f"{name} is not {WHAT}: no column is named like <var>_0tx")


def _read_rows(
    table: CsvTable, columns: dict[str, list[str]], used: list[str], factor: np.ndarray, policy: str
) -> tuple[_Rows, dict[str, int]]:
    """The rows without bad cells in `used` (see _bad_rows), and how many were dropped for each reason."""
    scale = dict(zip([*columns["x0"], *columns["x1"]], [*factor, *factor]))
    bad, rows_dropped = _bad_rows(table, used, scale, policy)
    keep = np.ones(table.values.shape[0], dtype=bool)
    keep[bad] = False
    rows = np.flatnonzero(keep)
    if rows.size == 0:
        raise LogFileError(f"{table.path.name} holds no usable rows (of {table.values.shape[0]})")
    log = _Rows(
        rows=rows,
        lines=table.lines[rows],
        index=table.column(INDEX)[rows],
        x0=np.stack([table.column(c)[rows] for c in columns["x0"]], axis=1),
        x1=np.stack([table.column(c)[rows] for c in columns["x1"]], axis=1),
        actions=np.stack([table.column(c)[rows] for c in ACTIONS], axis=1),
        step_s=table.column(STEP_MS)[rows] / 1e3 if table.has(STEP_MS) else None,
        flight_ms=table.column(FLIGHT_MS)[rows] if table.has(FLIGHT_MS) else None,
    )
    return log, rows_dropped


def _check_steps(log: _Rows, name: str) -> None:
    """Refuse a step that does not move time forward (LogFileError naming its line)."""
    if log.step_s is not None and np.any(log.step_s <= 0):
        row = int(np.argmax(log.step_s <= 0))
        raise LogFileError(
            f"{name} line {log.lines[row]}: {STEP_MS} is {1e3 * log.step_s[row]:g} ms: time must move forward"
        )


def _new_flights(log: _Rows, follows: np.ndarray, name: str) -> np.ndarray:
    """Where a new flight starts between consecutive rows: the flight clock falling back (LogFileError
    where it does so inside a continuous run), or without a clock every row-index jump."""
    if log.flight_ms is None:
        return ~follows  # no flight clock: every continuous run counts as its own flight
    backwards = np.diff(log.flight_ms) < 0
    inside = np.flatnonzero(backwards & follows)
    if inside.size:
        row = int(inside[0]) + 1
        raise LogFileError(
            f"{name} line {log.lines[row]}: {FLIGHT_MS!r} goes back from {log.flight_ms[row - 1]:g} to "
            f"{log.flight_ms[row]:g} ms inside a continuous run of rows (a new flight starts only "
            "after a row-index jump)"
        )
    return backwards


def _episode_runs(log: _Rows, name: str) -> _Runs:
    """Episodes: runs of rows that follow one another in the index, in one flight, and chain."""
    follows = np.diff(log.index) == 1
    new_flight = _new_flights(log, follows, name)
    scale = np.maximum(np.abs(log.x1[:-1]), np.abs(log.x0[1:])) + 1.0
    chains = np.all(np.abs(log.x1[:-1] - log.x0[1:]) <= _CHAIN_TOLERANCE * scale, axis=1)
    skipped_between = np.diff(log.rows) != 1  # a dropped bad row lies between them
    breaks = ~follows | new_flight | ~chains | skipped_between
    reasons = np.where(
        new_flight,
        "new_flight",
        np.where(skipped_between, "bad_row", np.where(~follows, "row_index_jump", "chain_break")),
    )
    starts = np.concatenate([[0], np.flatnonzero(breaks) + 1])
    stops = np.concatenate([np.flatnonzero(breaks) + 1, [log.rows.size]])
    ends = [str(reasons[s - 1]) for s in stops[:-1]] + ["end_of_log"]
    flight_of_run = np.cumsum(np.concatenate([[0], new_flight[starts[1:] - 1]]))
    return _Runs(starts, stops, ends, flight_of_run)


def _varying_variables(x0: np.ndarray, x1: np.ndarray, dropped: dict[str, str], name: str) -> list[int]:
    """The variables whose readings vary (a constant one teaches nothing), recording the others in
    `dropped`; LogFileError when none varies."""
    constant = [i for i in range(x0.shape[1]) if np.ptp(np.concatenate([x0[:, i], x1[:, i]])) == 0.0]
    for i in constant:
        dropped[VARIABLES[i][1]] = f"constant {x0[0, i]:g} {UNITS[VARIABLES[i][2]]} in every row"
    kept = [i for i in range(x0.shape[1]) if i not in constant]
    if not kept:
        raise LogFileError(f"{name}: every observation column is constant; nothing to learn from")
    return kept


def _channels(table: CsvTable, log: _Rows, dropped: dict[str, str]) -> _Channels:
    """The logged step duration, battery voltage and airborne flag that vary (the constant ones are
    recorded in `dropped`)."""
    values, names, units = [], [], []
    for channel, unit, column in (
        ("dt", "s", log.step_s),
        ("vbat", "V", table.column(VBAT_MV)[log.rows] / 1e3 if table.has(VBAT_MV) else None),
        ("airborne", "", None if log.flight_ms is None else (log.flight_ms >= 0).astype(np.float64)),
    ):
        if column is None:
            continue
        if np.ptp(column) == 0.0:
            dropped[channel] = f"constant {column[0]:g}{' ' + unit if unit else ''} in every row"
            continue
        values.append(column)
        names.append(channel)
        units.append(unit)
    stacked = np.stack(values, axis=1) if values else np.zeros((log.rows.size, 0))
    return _Channels(stacked, tuple(names), tuple(units))


def _timing(options: ImportOptions, log: _Rows) -> _Timing:
    """The control period (--dt, else the median logged step) and the spread of the logged steps."""
    if options.dt is not None:
        control_dt, source = float(options.dt), "--dt"
    else:
        control_dt, source = float(np.median(log.step_s)), "timestamps"
    airborne = (
        None if log.flight_ms is None else _airborne_seconds(log.flight_ms >= 0, log.step_s, control_dt)
    )
    if log.step_s is None:
        return _Timing(control_dt, source, {}, 0, float(log.rows.size * control_dt), airborne)
    quantiles = np.quantile(log.step_s, [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0])
    spread = dict(zip(("min", "p5", "q25", "median", "q75", "p95", "max"), quantiles.tolist()))
    long_steps = int(np.sum(log.step_s > LONG_STEP * control_dt))
    return _Timing(control_dt, source, spread, long_steps, float(log.step_s.sum()), airborne)


def _episodes(
    runs: _Runs, x0: np.ndarray, x1: np.ndarray, actions: np.ndarray, channels: np.ndarray
) -> tuple[list, list]:
    """Each run as an episode (no state, observations x0 then the last x1, the actions) and its
    channels (the last row's held for the final observation)."""
    episodes, episode_channels = [], []
    for a, b in zip(runs.starts, runs.stops):
        obs = np.concatenate([x0[a:b], x1[b - 1 : b]])
        episodes.append((np.zeros((b - a + 1, 0)), obs, actions[a:b]))
        episode_channels.append(np.concatenate([channels[a:b], channels[b - 1 : b]]))
    return episodes, episode_channels


def _notes(
    dropped: dict[str, str], check_notes: list[str], timing: _Timing, ignored: list[str]
) -> tuple[str, ...]:
    """What a user should know about the import, one line each."""
    notes = [f"dropped {n}: {why}" for n, why in dropped.items()] + check_notes
    spread, control_dt = timing.spread, timing.control_dt
    if timing.source == "--dt" and spread and not 0.5 <= control_dt / spread["median"] <= 2.0:
        notes.append(
            f"--dt {control_dt:g} s is {control_dt / spread['median']:.3g}x the log's median step "
            f"({1e3 * spread['median']:.1f} ms): --dt is in seconds"
        )
    if ignored:
        notes.append(
            f"not imported: {len(ignored)} column(s) ({_abbreviate(ignored)}); the next state is _1fx, "
            "history comes from the episodes themselves"
        )
    return tuple(notes)


def _meta(
    robot: str,
    table: CsvTable,
    options: ImportOptions,
    units: _Units,
    kept: list[int],
    action_range: tuple[float, float],
    channels: _Channels,
    runs: _Runs,
    report: ImportReport,
) -> DatasetMeta:
    """The imported dataset's metadata: what was kept, in which units, and where it came from."""
    return DatasetMeta.made_on(
        RobotIdentity(robot),  # real data: no MJCF made them, so no digest or file
        report.control_dt,
        variables=tuple(VARIABLES[i][1] for i in kept),
        units=tuple(UNITS[VARIABLES[i][2]] for i in kept),
        state_variables=(),
        controller=None,
        end_reasons=tuple(runs.ends),
        action_names=ACTION_NAMES,
        action_unit="pwm",
        action_range=action_range,
        channels=channels.names,
        channel_units=channels.units,
        flights=tuple(int(f) for f in runs.flight_of_run),
        source_file=table.path.name,
        source_sha256=table.sha256,
        source_format=FORMAT,
        import_options={**options.to_json(), "accel_units": units.accel_units, "negate": list(units.negate)},
        import_report=report.to_json(),
    )


def _columns(table: CsvTable) -> dict[str, list[str]]:
    """The log's column names for each variable's _0tx, _1fx and (optional) _0dx; LogFileError if missing."""
    found: dict[str, list[str]] = {"x0": [], "x1": [], "dx": []}
    missing = []
    if not table.names or table.names[0] != INDEX:
        missing.append("the row index (a first, unnamed column)")
    for var, _, _ in VARIABLES:
        for key, suffix in (("x0", "0tx"), ("x1", "1fx"), ("dx", "0dx")):
            column = f"{var}_{suffix}"
            if not table.has(column) and column in ALIASES and table.has(ALIASES[column]):
                column = ALIASES[column]
            if table.has(column):
                found[key].append(column)
            elif key == "dx":
                found[key].append("")
            else:
                missing.append(column)
    missing += [c for c in ACTIONS if not table.has(c)]
    if missing:
        raise LogFileError(f"{table.path.name} lacks required column(s): {', '.join(missing)}")
    return found


def _bad_rows(
    table: CsvTable, used: list[str], scale: dict[str, float], policy: str
) -> tuple[np.ndarray, dict[str, int]]:
    """The rows to drop, and how many for each reason: a cell in `used` that is empty, not a number or
    not finite, or one not finite once converted to mjlearn's units (`scale`: 1e308 g is inf in m/s^2).
    With `policy` "error", raise LogFileError naming the first such cell's line and column instead."""
    empty, empty_at = table.bad_cells(used)
    bad, bad_at = table.bad_cells(used, scale)  # the empty ones and the ones out of range
    if bad.size and policy == "error":
        row = int(bad[0])
        if row in empty_at:
            problem = f"empty or non-numeric cell in column {empty_at[row]!r}"
        else:
            column = bad_at[row]
            problem = (
                f"{column} is {table.column(column)[row]:g}, which is not finite once converted to "
                f"mjlearn's units (x {abs(scale[column]):g})"
            )
        raise LogFileError(
            f"{table.path.name} line {table.lines[row]}: {problem} (use --on-bad-row skip to drop such rows)"
        )
    return bad, {EMPTY_CELLS: int(empty.size), OUT_OF_RANGE: int(bad.size - empty.size)}


def _action_range(options: ImportOptions, robot: str) -> tuple[float, float]:
    if options.action_range is not None:
        return float(options.action_range[0]), float(options.action_range[1])
    known = log_airframe(robot)
    if known is None:
        raise ConfigError(f"no known PWM range for robot {robot!r}: give one with --action-range LOW,HIGH")
    return known.pwm.low, known.pwm.high


def _check_actions(actions: np.ndarray, lines: np.ndarray, low: float, high: float, name: str) -> None:
    outside = (actions < low) | (actions > high)
    if outside.any():
        row, motor = np.argwhere(outside)[0]
        raise LogFileError(
            f"{name} line {lines[row]}: {ACTIONS[motor]} is {actions[row, motor]:g}, outside the declared "
            f"range [{low:g}, {high:g}] (pwm; see --action-range)"
        )


def _abbreviate(names: list[str], shown: int = 4) -> str:
    return ", ".join(names[:shown]) + (f", ... {len(names) - shown} more" if len(names) > shown else "")


def _factor(kind: str, accel_units: str) -> float:
    if kind in ("rate", "angle"):
        return float(np.pi / 180.0)
    return STANDARD_GRAVITY if accel_units == "g" else 1.0


def _airborne_seconds(airborne: np.ndarray, step_s: np.ndarray | None, control_dt: float) -> float:
    """The logged time spent airborne: the steps whose row the flight clock marks as in flight."""
    steps = np.full(airborne.shape, control_dt) if step_s is None else step_s
    return float(steps[airborne].sum())


def _checks(table, rows, columns, x0, x1, factor, step_s, names, dropped) -> dict:
    """How often _0dx disagrees with _1fx - _0tx, and whether attitude rates agree with the gyro."""
    checks: dict = {"next_state": "_1fx"}
    notes: list[str] = []
    logged = [c for c in columns["dx"] if c]
    if len(logged) == len(names):
        dx = np.stack([table.column(c)[rows] for c in columns["dx"]], axis=1) * factor
        difference = np.abs(dx - (x1 - x0))
        angles = [i for i, n in enumerate(names) if n in ("roll", "pitch", "yaw")]
        difference[:, angles] = np.abs(wrap_angle(dx[:, angles] - (x1 - x0)[:, angles]))
        disagree = np.any(difference > 1e-6 * (np.abs(dx) + 1.0), axis=1)
        checks["dx_disagrees_rows"] = int(disagree.sum())
    if step_s is not None:
        slopes = {}
        for angle, rate in (("roll", "gx"), ("pitch", "gy"), ("yaw", "gz")):
            if rate in dropped or angle in dropped:
                continue
            i, j = names.index(angle), names.index(rate)
            short = step_s <= LONG_STEP * np.median(step_s)
            change = wrap_angle(x1[short, i] - x0[short, i]) / step_s[short]
            gyro = 0.5 * (x0[short, j] + x1[short, j])
            slopes[angle] = float(change @ gyro / max(gyro @ gyro, 1e-300))
            if slopes[angle] < 0:
                notes.append(
                    f"{angle} changes against {rate} (slope {slopes[angle]:.2f}, expected ~1): its sign "
                    "convention differs; see --negate"
                )
        checks["angle_rate_over_gyro"] = slopes
    if "az" not in dropped:
        median_az = float(np.median(x0[:, names.index("az")]))
        checks["median_az"] = median_az
        if median_az < 0:
            notes.append(
                f"median az is {median_az:.2f} m/s^2: mjlearn's accelerometer reads +g at rest (z up); "
                "the log's z axis may point down (see --negate)"
            )
        elif not STANDARD_GRAVITY / 3 <= median_az <= 3 * STANDARD_GRAVITY:  # thrust holds a flyer near g
            notes.append(
                f"median az is {median_az:.3g} m/s^2, far from g ({STANDARD_GRAVITY} m/s^2) for a flying "
                "robot: check --accel-units"
            )
    checks["notes"] = notes
    return checks
