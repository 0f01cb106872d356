"""Identifying a robot from its flights: multi-step prediction error minimised over the parameters.

The residuals are the windows' predicted minus logged observations (mjlearn.calibration.shooting),
each variable divided by the spread of its one-step changes, so that rates, angles and accelerations
weigh alike. scipy's `least_squares` (trust region reflective, bounded) fits the continuous
parameters at each latency 0..max; the latency with the least cost wins (a profile: latency is whole
control steps). The 95 % intervals come from the Jacobian at the optimum, (J^T J)^-1 times the
residual variance; windows do not overlap (stride = k by default), but rows inside a window share
their start, so the intervals are a lower bound on the uncertainty, not a guarantee.

Sensor noise is read from the one-step residuals r_t at the optimum: var(r_t) + cov(r_t, r_t+1)
per variable, which is the measurement noise's variance both where a row's own noise carries into
the next prediction (gyro, attitude: r = n_t+1 - n_t) and where it does not (accelerometer: r = n_t+1).
Without a gyro a window's start rate comes from the angles' last rows, whose noise enters r too: the
angles' estimate is divided by that gain (`Shooter.angle_noise_gain`).
The z moment of inertia is fitted as its place in the interval a rigid body allows it,
[|I_x - I_y|, I_x + I_y] (a fraction in [0.05, 1]), so every candidate is a rigid body MuJoCo
compiles, whatever the x and y moments; its interval is the fraction's at the identified I_x, I_y.
Its interval comes from 20 contiguous blocks of the residuals.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from mjlearn.calibration.shooting import MIN_TAU_STEPS, Parameters, Shooter, Windows, nominal
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.robots import Robot

Z95 = 1.959963984540054
NOISE_BLOCKS = 20
REPORT_K = (1, 3, 10, 25)
_BOUNDS = {
    "thrust_scale": (0.3, 3.0),
    "curvature": (-0.9, 3.0),
    "inertia_scale": (0.2, 20.0),
    "gyro_bias": (-1.0, 1.0),
}
MAX_TAU = 0.5  # s: the lag's upper bound
MIN_RATE_TAU = 0.005  # s: the rate damping's upper bound, mean nominal moment / d >= this
SCALARS = ("curvature", "motor_tau", "rate_damping")
YAW_FRACTION = (
    0.05,
    1.0,
)  # bounds of I_z's place in [|I_x - I_y|, I_x + I_y]: a rigid body's triangle inequalities


@dataclass(frozen=True)
class CalibrationConfig:
    """How `mjlearn calibrate` fits."""

    k: int = 10  # control steps per shooting window
    stride: int | None = None  # rows between window starts; None: k (windows do not overlap)
    max_latency: int = 3  # latencies 0..max_latency are profiled
    max_nfev: int = 40  # least_squares evaluations per latency
    threads: int = 1  # MuJoCo rollout threads
    warm_seconds: float = 0.1  # s of an episode before its first window: the motors' unobserved state
    # is computed from the commands and needs their history

    def __post_init__(self) -> None:
        for name in ("k", "max_nfev", "threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        if self.stride is not None and (not isinstance(self.stride, int) or self.stride < 1):
            raise ConfigError(f"stride must be a whole number >= 1, got {self.stride!r}")
        if not (isinstance(self.warm_seconds, (int, float)) and 0 <= self.warm_seconds < float("inf")):
            raise ConfigError(f"warm_seconds must be a finite number >= 0, got {self.warm_seconds!r}")
        if not isinstance(self.max_latency, int) or not 0 <= self.max_latency <= 10:
            raise ConfigError(f"max_latency must be a whole number in 0..10, got {self.max_latency!r}")


@dataclass(frozen=True)
class Fit:
    """What calibration found on the training flights."""

    parameters: Parameters
    intervals: dict  # parameter -> list of [low, high] per component (95 %)
    noise: dict  # variable -> {"std": s, "interval": [low, high]}
    latency_cost: dict  # latency -> least-squares cost at its optimum
    windows: int  # training windows
    cost: float


def layout(shooter: Shooter) -> list[tuple[str, int]]:
    """(parameter, size) of the continuous vector, in order."""
    nu = shooter.model.nu
    parts = [("thrust_scale", nu), ("curvature", 1 if shooter.pwm else 0), ("inertia_scale", 3)]
    bias = ("gyro_bias", 3 if shooter.gyro else 0)  # without a gyro there is no bias to fit
    return [p for p in [*parts, ("motor_tau", 1), bias, ("rate_damping", 1)] if p[1]]


def _yaw_room(shooter: Shooter, scale) -> tuple[float, float]:
    """(lowest, highest) z moment a rigid body with these x and y inertia scales may have."""
    x, y = shooter.nominal_inertia[:2] * np.asarray(scale)[:2]
    return abs(x - y), x + y


def _yaw_fraction(shooter: Shooter, scale) -> float:
    """Where the z moment at these inertia scales lies between _yaw_room's ends (0 to 1)."""
    low, high = _yaw_room(shooter, scale)
    return float((shooter.nominal_inertia[2] * scale[2] - low) / (high - low))


def _damping_unit(shooter: Shooter) -> float:
    """N m s/rad per unit of the fitted rate damping: the nominal mean principal moment, so that the
    fitted number is a rate (1/s, the inverse of the body-rate time constant at nominal inertia) of
    order 1-100 whatever the robot's size."""
    return float(shooter.nominal_inertia.mean())


def to_vector(p: Parameters, shooter: Shooter) -> np.ndarray:
    """The continuous parameters; the z inertia enters as its place between a rigid body's bounds."""
    parts = []
    for name, _ in layout(shooter):
        value = np.atleast_1d(np.asarray(getattr(p, name), float)).copy()
        if name == "inertia_scale":
            value[2] = _yaw_fraction(shooter, value)
        elif name == "rate_damping":
            value = value / _damping_unit(shooter)
        parts.append(value)
    return np.concatenate(parts)


def from_vector(x: np.ndarray, shooter: Shooter, latency: int) -> Parameters:
    values, i = {}, 0
    for name, size in layout(shooter):
        chunk = [float(v) for v in x[i : i + size]]
        if name == "inertia_scale":
            low, high = _yaw_room(shooter, chunk)
            chunk[2] = float((low + chunk[2] * (high - low)) / shooter.nominal_inertia[2])
        elif name == "rate_damping":
            chunk[0] *= _damping_unit(shooter)
        values[name] = chunk[0] if name in SCALARS else tuple(chunk)
        i += size
    values.setdefault("curvature", 0.0)
    values.setdefault("gyro_bias", (0.0, 0.0, 0.0))
    return Parameters(latency=latency, **values)


def bounds(shooter: Shooter) -> tuple[np.ndarray, np.ndarray]:
    low, high = [], []
    for name, size in layout(shooter):
        if name == "motor_tau":
            lo, hi = MIN_TAU_STEPS * shooter.h, MAX_TAU
        elif name == "rate_damping":  # up to a body-rate time constant of MIN_RATE_TAU (nominal inertia)
            lo, hi = 0.0, 1.0 / MIN_RATE_TAU
        else:
            lo, hi = _BOUNDS[name]
        low += [lo] * size
        high += [hi] * size
        if name == "inertia_scale":
            low[-1], high[-1] = YAW_FRACTION
    return np.array(low), np.array(high)


def change_scale(shooter: Shooter) -> np.ndarray:
    """(d,) the spread of each variable's one-step change on these rows (1 where it never changes)."""
    change = shooter.difference(shooter.next_obs, shooter.obs)
    scale = change.std(axis=0)
    return np.where(scale > 1e-12, scale, 1.0)


def residuals(shooter: Shooter, p: Parameters, windows: Windows, scale: np.ndarray) -> np.ndarray:
    """Flattened (W * k * d) scaled prediction errors."""
    error = shooter.difference(shooter.predict(p, windows), shooter.truth(windows))
    return (error / scale).ravel()


def identify(robot: Robot, train: Dataset, config: CalibrationConfig, progress=None) -> Fit:
    """Fit the robot's parameters to `train`'s flights. Raises ConfigError when the data has no window
    of `config.k` airborne rows or lacks the attitude."""
    shooter = Shooter(robot, train, config.threads)
    warm = warm_rows(config, train.meta.control_dt)
    windows = shooter.windows(config.k, config.stride or config.k, warm=warm)
    if len(windows.start) < 2:
        raise ConfigError(
            f"the training flights hold {len(windows.start)} window(s) of {config.k} airborne control "
            f"steps; calibration needs 2 or more (use a smaller --k)"
        )
    scale = change_scale(shooter)
    low, high = bounds(shooter)
    x0 = np.clip(to_vector(nominal(robot), shooter), low, high)
    results = {}
    for latency in range(config.max_latency + 1):
        result = least_squares(
            lambda x, latency=latency: residuals(shooter, from_vector(x, shooter, latency), windows, scale),
            x0,
            bounds=(low, high),
            x_scale="jac",
            diff_step=1e-4,
            max_nfev=config.max_nfev,
        )
        results[latency] = result
        if progress:
            progress(f"latency {latency}: cost {result.cost:.6g} after {result.nfev} evaluations")
    best = min(results, key=lambda latency: results[latency].cost)
    result = results[best]
    parameters = from_vector(result.x, shooter, best)
    return Fit(
        parameters=parameters,
        intervals=_intervals(result, shooter, best),
        noise=sensor_noise(shooter, parameters, warm),
        latency_cost={latency: float(r.cost) for latency, r in results.items()},
        windows=len(windows.start),
        cost=float(result.cost),
    )


def warm_rows(config: CalibrationConfig, control_dt: float) -> int:
    """Rows of an episode before its first window: the latency's and the motors' history."""
    return config.max_latency + 1 + int(np.ceil(config.warm_seconds / control_dt))


def _intervals(result, shooter: Shooter, latency: int) -> dict:
    """95 % intervals per parameter from (J^T J)^-1 times the residual variance."""
    jac = result.jac
    dof = max(jac.shape[0] - jac.shape[1], 1)
    variance = 2.0 * result.cost / dof
    covariance = np.linalg.pinv(jac.T @ jac) * variance
    half = Z95 * np.sqrt(np.maximum(np.diag(covariance), 0.0))
    out, i = {}, 0
    for name, size in layout(shooter):
        out[name] = [[float(result.x[j] - half[j]), float(result.x[j] + half[j])] for j in range(i, i + size)]
        if name == "inertia_scale":  # the fraction's interval at the identified I_x, I_y
            low, high = _yaw_room(shooter, result.x[i : i + 2])
            z = [
                low + f * (high - low) for f in (result.x[i + 2] - half[i + 2], result.x[i + 2] + half[i + 2])
            ]
            out[name][2] = [float(v / shooter.nominal_inertia[2]) for v in z]
        elif name == "rate_damping":  # in N m s/rad, as the parameter
            out[name] = [[bound * _damping_unit(shooter) for bound in out[name][0]]]
        i += size
    out["latency"] = [[latency, latency]]
    return out


def sensor_noise(shooter: Shooter, p: Parameters, warm: int) -> dict:
    """Each variable's measurement noise std from the one-step residuals (see the module docstring)."""
    windows = shooter.windows(1, 1, warm=warm)
    r = shooter.difference(shooter.predict(p, windows), shooter.truth(windows))[:, 0]  # (W, d)
    start = windows.start
    pair = np.flatnonzero(
        (start[1:] == start[:-1] + 1) & (shooter.episode[start[1:]] == shooter.episode[start[:-1]])
    )
    out, angles = {}, shooter.angle_columns()
    for i, name in enumerate(shooter.variables):
        gain = float(np.sqrt(shooter.angle_noise_gain())) if i in angles else 1.0
        estimate = _noise_std(r[:, i], pair) / gain
        blocks = [_noise_std(r[:, i], b) / gain for b in np.array_split(pair, NOISE_BLOCKS) if len(b) > 1]
        spread = Z95 * float(np.std(blocks)) / np.sqrt(len(blocks)) if len(blocks) > 1 else float("nan")
        out[name] = {"std": estimate, "interval": [max(estimate - spread, 0.0), estimate + spread]}
    return out


def _noise_std(r: np.ndarray, pair: np.ndarray) -> float:
    a, b = r[pair], r[pair + 1]
    centred_a, centred_b = a - a.mean(), b - b.mean()
    variance = float((centred_a**2).mean()) + float((centred_a * centred_b).mean())
    return float(np.sqrt(max(variance, 0.0)))


def kstep_nmse(robot: Robot, data: Dataset, p: Parameters, warm: int, ks=REPORT_K, threads: int = 1) -> dict:
    """Held-out k-step NMSE per variable and their mean, for each k the data has windows of: the
    error of the shot prediction k rows ahead over the variance of the true k-row change (as
    mjlearn.evaluation's k-step error normalises)."""
    return shooter_kstep(Shooter(robot, data, threads), p, warm, ks)


def shooter_kstep(shooter: Shooter, p: Parameters, warm: int, ks=REPORT_K) -> dict:
    """`kstep_nmse` through a given shooter (its data, and its way of flying the windows)."""
    out = {}
    for k in ks:
        windows = shooter.windows(k, 1, warm=warm)
        if len(windows.start) < 2:
            continue
        error = shooter.difference(shooter.predict(p, windows)[:, -1], shooter.truth(windows)[:, -1])
        change = shooter.difference(shooter.truth(windows)[:, -1], shooter.obs[windows.start])
        variance = change.var(axis=0)
        per = {
            v: float((error[:, i] ** 2).mean() / variance[i])
            for i, v in enumerate(shooter.variables)
            if variance[i] > 1e-24
        }
        out[k] = {"mean": float(np.mean(list(per.values()))), "variables": per, "windows": len(windows.start)}
    return out


def with_latency(p: Parameters, latency: int) -> Parameters:
    return dataclasses.replace(p, latency=latency)
