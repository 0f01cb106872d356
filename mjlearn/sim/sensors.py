"""Observation sets and sensor models: what the robot's sensors report, beside the ground truth.

An `ObservationModel` is the episode loop's `Observer`. It picks variables from the task's
observation (the true 12-state and the raw IMU sensors), adds a constant offset drawn once per episode
(bias) and Gaussian noise, and samples at its own measurement rate, holding the last measurement in
between (zero-order hold), like the Ionocraft's 9-axis IMU at 100 Hz. With an onboard attitude filter
(`mjlearn.sim.attitude_filter`) roll, pitch and yaw carry the filter's low-passed error instead of each
reading's white noise. `ObservationModel.for_robot` takes all of these from the robot file
(`robot_sensors`): its IMU rate, noise and bias, the motion-capture noise of the full state and the
attitude filter's time constant. Sets:
- `full`: the ground-truth 12-state of eq. (10) (`mjlearn.robots.state.STATE_NAMES`);
- `imu`: accelerometer (ax, ay, az), gyro (gx, gy, gz) and the Euler angles roll, pitch, yaw
  computed from the IMU's framequat sensor;
- any comma-separated subset of the variables below. In a named subset roll/pitch/yaw are the IMU's
  (framequat) angles, the only attitude sensor; they equal the state's Euler angles up to rounding.
A measurement due at time k / rate is taken at the first control step at or after it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.robots import Robot
from mjlearn.robots.state import (
    ANGLE_NAMES,
    IMU_NAMES,
    IMU_UNITS,
    STATE_NAMES,
    STATE_UNITS,
    quat_to_euler,
)
from mjlearn.sim.attitude_filter import AttitudeFilter

_IMU_SOURCES = [("accelerometer", i) for i in range(3)] + [("gyro", i) for i in range(3)]
_IMU_SOURCES += [("euler", i) for i in range(3)]

# variable -> (source in the observation, column, unit); "euler" is derived from "orientation"
VARIABLES: dict[str, tuple[str, int, str]] = {
    name: ("state", i, unit) for i, (name, unit) in enumerate(zip(STATE_NAMES, STATE_UNITS))
}
VARIABLES.update({n: (*src, u) for n, src, u in zip(IMU_NAMES, _IMU_SOURCES, IMU_UNITS)})
SETS: dict[str, tuple[tuple[str, str, int], ...]] = {  # set -> (name, source, column) per variable
    "full": tuple((n, "state", i) for i, n in enumerate(STATE_NAMES)),
    "imu": tuple((n, *src) for n, src in zip(IMU_NAMES, _IMU_SOURCES)),
}
_TIME_SLACK = 1e-9  # seconds: a measurement due at t counts as taken at t - slack (float rounding)


def _resolve(spec: str | Sequence[str]) -> tuple[tuple[str, str, int], ...]:
    if isinstance(spec, str) and spec in SETS:
        return SETS[spec]
    names = [n.strip() for n in spec.split(",")] if isinstance(spec, str) else list(spec)
    if not names or any(not n for n in names):
        raise ConfigError(f"observation set must be full, imu or comma-separated variables, got {spec!r}")
    for name in names:
        if name not in VARIABLES:
            raise UnknownNameError("observation variable", name, [*SETS, *VARIABLES])
    if len(set(names)) != len(names):
        raise ConfigError(f"observation variables must not repeat, got {spec!r}")
    return tuple((n, VARIABLES[n][0], VARIABLES[n][1]) for n in names)


def _per_variable(name: str, value, variables: tuple[str, ...]) -> np.ndarray:
    std = np.asarray(value, dtype=float)
    std = np.full(len(variables), float(std)) if std.ndim == 0 else std
    if std.shape != (len(variables),):
        raise ConfigError(
            f"{name} must be one std or one per variable ({len(variables)}: {', '.join(variables)}), "
            f"got {std.size}"
        )
    if not np.all(np.isfinite(std) & (std >= 0)):
        raise ConfigError(f"{name} std must be finite and >= 0, got {std.tolist()}")
    return std.copy()


def _robot_source_noise(robot: Robot, source: str, column: int) -> tuple[float, float]:
    """(noise std, per-episode bias std) of one observed variable on this robot.

    The full state is what a lab with motion capture sees: mocap position, velocity and attitude noise,
    and body rates from the gyro with its bias calibrated out (noise only). IMU variables carry the
    IMU's noise and bias; roll/pitch/yaw from the IMU's orientation its attitude noise.
    """
    p = robot.params
    if source == "state":
        key = ("mocap_position_noise", "mocap_velocity_noise", "mocap_attitude_noise", "gyro_noise")[
            column // 3
        ]
        values = p[key]
        return float(values[column % 3 if len(values) == 3 else 0]), 0.0
    if source == "euler":
        return float(p["imu_attitude_noise"][0]), 0.0
    prefix = "gyro" if source == "gyro" else "accel"
    return float(p[f"{prefix}_noise"][column]), float(p[f"{prefix}_bias"][column])


def robot_sensors(robot: Robot, spec: str | Sequence[str] = "full") -> dict:
    """The sensor model a robot file gives for observation set `spec`: noise and bias std per variable,
    the measurement rate (the IMU's `imu_rate` for sets that read the IMU; the full state, from
    motion capture, is measured every control step) and the attitude filter (its `attitude_filter_tau`,
    updated at each measurement). All zero / None for an ideal robot."""
    columns = _resolve(spec)
    noise, bias = zip(*(_robot_source_noise(robot, source, column) for _, source, column in columns))
    reads_imu = any(source != "state" for _, source, _ in columns)
    rate = robot.param("imu_rate")
    rate_hz = rate if reads_imu and rate > 0 else None
    tau = robot.param("attitude_filter_tau")
    period = robot.control_dt if rate_hz is None else 1.0 / rate_hz
    attitude_filter = AttitudeFilter(tau, period) if tau > 0 else None
    return {"noise": noise, "bias": bias, "rate_hz": rate_hz, "attitude_filter": attitude_filter}


class ObservationModel:
    """Sensors: chosen variables, per-episode bias and Gaussian noise per variable, sampled at `rate_hz`
    with a hold."""

    def __init__(
        self,
        spec: str | Sequence[str] = "full",
        noise: float | Sequence[float] = 0.0,
        rate_hz: float | None = None,
        bias: float | Sequence[float] = 0.0,
        attitude_filter: AttitudeFilter | None = None,
    ):
        """`noise`: std of each reading; `bias`: std of a constant offset drawn at each `reset` (one
        per episode); one value for all variables or one per variable, in the variables' units.
        `attitude_filter`: roll, pitch and yaw are that filter's estimate of readings with their noise."""
        columns = _resolve(spec)
        self.spec = spec if isinstance(spec, str) else ",".join(spec)
        self.variables = tuple(c[0] for c in columns)
        self.units = tuple(VARIABLES[c[0]][2] for c in columns)
        std = _per_variable("noise", noise, self.variables)
        if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(
                f"measurement rate must be a finite number of Hz > 0 (or None), got {rate_hz!r}"
            )
        self.noise = std  # std per variable, in the variable's units
        self.bias_std = _per_variable("bias", bias, self.variables)  # std of the per-episode offset
        self._has_noise = bool(np.any(std > 0))
        self._has_bias = bool(np.any(self.bias_std))
        self.rate_hz = None if rate_hz is None else float(rate_hz)  # None: measure every control step
        filtered = np.array([v in ANGLE_NAMES for v in self.variables])
        self.attitude_filter = attitude_filter if filtered.any() else None
        self._filtered = filtered if self.attitude_filter is not None else None
        self._sources = {
            s: np.array([c[2] for c in columns if c[1] == s]) for s in dict.fromkeys(c[1] for c in columns)
        }
        order = [i for s in self._sources for i, c in enumerate(columns) if c[1] == s]
        self._order = np.argsort(order)  # source-grouped columns -> variable order
        self.reset(None)

    @classmethod
    def for_robot(
        cls,
        robot: Robot,
        spec: str | Sequence[str] = "full",
        noise: float | Sequence[float] | None = None,
        rate_hz: float | None = None,
    ) -> ObservationModel:
        """The robot file's sensors for set `spec` (`robot_sensors`); `noise` / `rate_hz` override them."""
        sensors = robot_sensors(robot, spec)
        return cls(
            spec,
            sensors["noise"] if noise is None else noise,
            sensors["rate_hz"] if rate_hz is None else rate_hz,
            sensors["bias"],
            sensors["attitude_filter"],
        )

    def config(self) -> dict:
        """The observation config, as written into dataset metadata."""
        return {
            "obs": self.spec,
            "variables": list(self.variables),
            "units": list(self.units),
            "noise": self.noise.tolist(),
            "bias": self.bias_std.tolist(),
            "rate_hz": self.rate_hz,
            "attitude_filter": None
            if self.attitude_filter is None
            else {"tau": self.attitude_filter.tau, "period": self.attitude_filter.period},
        }

    def reset(self, seed: int | None) -> None:
        """Start an episode's stream: reseed, draw the episode's bias, forget the held measurement."""
        # a generator only for sensors that draw (~5 us an episode, a fast collection's 128 of them)
        self.rng = np.random.default_rng(seed) if self._has_noise or self._has_bias else None
        self.bias = self.rng.normal(0.0, 1.0, len(self.variables)) * self.bias_std if self._has_bias else 0.0
        self._held: np.ndarray | None = None
        self._sample: int | None = None  # index k of the last measurement, due at k / rate
        self._attitude_error: np.ndarray | None = None  # the attitude filter's error at its last update
        self._attitude_time = 0.0

    def true_values(self, observations: Mapping[str, np.ndarray]) -> np.ndarray:
        """(T, d) noise-free variables from task observations with a leading (T,) axis."""
        parts = []
        for source, columns in self._sources.items():
            values = quat_to_euler(observations["orientation"]) if source == "euler" else observations[source]
            parts.append(np.asarray(values, dtype=float)[..., columns])
        return np.concatenate(parts, axis=-1)[..., self._order]

    def measure(self, observations: Mapping[str, np.ndarray], times: np.ndarray) -> np.ndarray:
        """(T, d) what the sensors report at the (T,) `times`, continuing this episode's stream."""
        true = self.true_values(observations)
        times = np.asarray(times, dtype=float)
        if self.rate_hz is None:  # a fresh measurement at every call
            out = self._noisy(true, times)
        else:
            sample = np.floor(times * self.rate_hz + _TIME_SLACK * self.rate_hz)
            sample = sample.astype(np.int64)
            previous = np.concatenate([[-1 if self._sample is None else self._sample], sample[:-1]])
            fresh = sample != previous
            measured = self._noisy(true[fresh], times[fresh])
            slot = np.cumsum(fresh) - 1  # index into `measured` of each row's latest measurement
            out = np.empty_like(true)
            out[slot >= 0] = measured[slot[slot >= 0]]
            out[slot < 0] = self._held  # held from the previous call (the first call always measures)
            self._sample = int(sample[-1]) if len(sample) else self._sample
        if len(out):
            self._held = out[-1].copy()
        return out

    def _noisy(self, values: np.ndarray, times: np.ndarray) -> np.ndarray:
        values = values + self.bias
        if not self._has_noise:
            return values
        draws = self.rng.normal(0.0, 1.0, values.shape)  # one block: a batch and step by step agree
        noise = draws * self.noise
        if self._filtered is not None:
            noise[:, self._filtered] = self._attitude_errors(times, draws[:, self._filtered])
        return values + noise

    def _attitude_errors(self, times: np.ndarray, draws: np.ndarray) -> np.ndarray:
        """(T, k) the attitude filter's error at each of the fresh measurements' `times`, in turn."""
        std = self.noise[self._filtered]
        errors = np.empty((len(times), len(std)))
        for row, time in enumerate(times):
            elapsed = time - self._attitude_time
            self._attitude_error = self.attitude_filter.error(self._attitude_error, elapsed, std, draws[row])
            self._attitude_time = time
            errors[row] = self._attitude_error
        return errors

    def __call__(self, observation: Mapping[str, np.ndarray], time: float) -> np.ndarray:
        """One measurement at `time` (the episode loop's Observer protocol)."""
        return self.measure({k: np.asarray(v)[None] for k, v in observation.items()}, np.array([time]))[0]
