"""Reference trajectories for the `track` task: a position over time, its velocity and acceleration.

Every reference starts at rest at its own start point and ramps its progress up over its first
quarter period (progress s(t) = t^2 / (2 tau) for t < tau, t - tau / 2 after, tau = period / 4), so a
robot placed at the start meets a reference it can follow: s is C1, so positions and velocities are
continuous. Sizes and periods default to the robot's scale (`default_size`, `default_period`): the
Crazyflie's figure-8 is 1 m wide with an 8 s period, and a smaller robot gets a smaller, faster one
(period ~ sqrt(size), as at equal Froude number).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mjlearn.errors import ConfigError, UnknownNameError, check_positive
from mjlearn.robots import Robot

REFERENCES = ("circle", "figure8", "square", "step")
DEFAULT_REFERENCE = "figure8"
SIZE_PER_ROBOT_SIZE = 25.0  # a reference's width in robot sizes: 1.00 m for the Crazyflie (0.040 m)
CRAZYFLIE_SIZE_M = 0.040  # the size the periods below are quoted at
PERIOD_AT_CRAZYFLIE_S = 8.0  # the Crazyflie's period; others scale by sqrt(size / CRAZYFLIE_SIZE_M)
BOX_MARGIN = 0.9  # a reference must stay within this fraction of the flight box around the target


def default_size(robot: Robot) -> float:
    """Width of the reference in metres: SIZE_PER_ROBOT_SIZE robot sizes."""
    return SIZE_PER_ROBOT_SIZE * robot.size


def default_period(robot: Robot) -> float:
    """Seconds per lap: 8 s at the Crazyflie's size, scaled by sqrt(size) (equal Froude number)."""
    return PERIOD_AT_CRAZYFLIE_S * math.sqrt(robot.size / CRAZYFLIE_SIZE_M)


@dataclass(frozen=True)
class Reference:
    """A named planar reference around `center` (the hover target): `size` metres wide, one lap per
    `period` seconds (`step`: a jump of `size` in x at a quarter period)."""

    name: str
    size: float
    period: float
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    _corners: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.name not in REFERENCES:
            raise UnknownNameError("reference", self.name, REFERENCES)
        check_positive("reference size", self.size)
        check_positive("reference period", self.period)
        center = tuple(float(v) for v in self.center)
        if len(center) != 3 or not all(math.isfinite(v) for v in center):
            raise ConfigError(f"reference center must be a finite (x, y, z), got {self.center!r}")
        object.__setattr__(self, "center", center)
        half = 0.5 * self.size
        corners = np.array([[half, half], [-half, half], [-half, -half], [half, -half], [half, half]])
        object.__setattr__(self, "_corners", corners)

    def _progress(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ramped time s(t) and its first and second derivatives (see the module docstring)."""
        tau = 0.25 * self.period
        t = np.maximum(np.asarray(t, dtype=float), 0.0)
        ramping = t < tau
        s = np.where(ramping, t * t / (2 * tau), t - tau / 2)
        return s, np.where(ramping, t / tau, 1.0), np.where(ramping, 1.0 / tau, 0.0)

    def planar(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(..., 2) x-y offsets from the center, their velocities and accelerations at times `t`."""
        s, ds, dds = self._progress(t)
        w = 2.0 * math.pi / self.period
        r = 0.5 * self.size
        if self.name == "circle":  # start at +x, counter-clockwise
            p = r * np.stack([np.cos(w * s), np.sin(w * s)], -1)
            dp = r * w * np.stack([-np.sin(w * s), np.cos(w * s)], -1)
            d2p = -(w**2) * p
        elif self.name == "figure8":  # lemniscate of Gerono: width `size`, height size / 2
            p = np.stack([r * np.sin(w * s), 0.5 * r * np.sin(2 * w * s)], -1)
            dp = np.stack([r * w * np.cos(w * s), r * w * np.cos(2 * w * s)], -1)
            d2p = np.stack([-r * w * w * np.sin(w * s), -2 * r * w * w * np.sin(2 * w * s)], -1)
        elif self.name == "square":
            p, dp, d2p = self._square(s)
        else:  # step: hold the center, then jump `size` in x at a quarter period
            jumped = np.asarray(t, dtype=float) >= 0.25 * self.period
            p = np.stack([np.where(jumped, self.size, 0.0), np.zeros_like(s)], -1)
            return p, np.zeros_like(p), np.zeros_like(p)
        ds, dds = ds[..., None], dds[..., None]
        return p, dp * ds, d2p * ds * ds + dp * dds

    def _square(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Through the four corners at constant speed along the sides (one side per quarter period)."""
        phase = np.mod(s / self.period, 1.0) * 4.0
        side = np.minimum(np.floor(phase).astype(int), 3)
        along = (phase - side)[..., None]
        start, end = self._corners[side], self._corners[side + 1]
        velocity = (end - start) * (4.0 / self.period)
        return start + along * (end - start), velocity, np.zeros_like(velocity)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(..., 3) world positions, velocities and accelerations at times `t` (z holds the center's)."""
        p, dp, d2p = self.planar(t)
        zeros = np.zeros(p.shape[:-1] + (1,))
        position = np.concatenate([p, zeros], -1) + np.asarray(self.center)
        return position, np.concatenate([dp, zeros], -1), np.concatenate([d2p, zeros], -1)

    def position(self, t) -> np.ndarray:
        """(..., 3) world positions at times `t`."""
        return self.sample(t)[0]

    def points(self, t0: float, count: int, dt: float) -> np.ndarray:
        """(count, 3) positions at t0, t0 + dt, ..., the reference over a horizon."""
        return self.position(t0 + dt * np.arange(count))

    def reach(self) -> np.ndarray:
        """(3,) the largest |offset| from the center over a lap, per axis (for the flight box check)."""
        times = np.linspace(0.0, 1.5 * self.period, 2001)
        return np.abs(self.position(times) - np.asarray(self.center)).max(axis=0)

    def check_inside(self, box: Sequence[float]) -> None:
        """Raises ConfigError when the reference leaves BOX_MARGIN of the flight box `box` (half-widths
        around the center)."""
        reach, limit = self.reach(), BOX_MARGIN * np.asarray(box, dtype=float)
        if np.any(reach > limit):
            axis = "xyz"[int(np.argmax(reach / limit))]
            raise ConfigError(
                f"reference {self.name!r} of size {self.size:g} m reaches {reach.max():.3g} m from the "
                f"target in {axis}, beyond {BOX_MARGIN:g} of the flight box (half-widths "
                f"{', '.join(f'{v:g}' for v in box)} m): choose a smaller --task-option size"
            )


def make_reference(
    name: str,
    robot: Robot,
    size: float | None = None,
    period: float | None = None,
    center: Sequence[float] | None = None,
) -> Reference:
    """The named reference for `robot`, sized to it unless given, checked against its flight box.

    Raises UnknownNameError for an unknown name and ConfigError for a size or period not positive or
    a reference that leaves the flight box.
    """
    center = (0.0, 0.0, robot.param("hover_height")) if center is None else center
    reference = Reference(
        name,
        default_size(robot) if size is None else float(size),
        default_period(robot) if period is None else float(period),
        tuple(center),
    )
    reference.check_inside(robot.params["flight_box"])
    return reference


def feedforward(points: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(3,) position, velocity and acceleration of a reference now, from its (H + 1, 3) points spaced
    `step_s` apart (an observation's `reference`): second-order one-sided differences (exact for a
    quadratic), so a controller reads no future it is not given. Raises ConfigError for fewer than 4
    points or points not finite."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 4 or not np.all(np.isfinite(points)):
        raise ConfigError(f"a reference must be a finite (H + 1, 3) array with H >= 3, got {points.shape}")
    p0, p1, p2, p3 = points[:4]
    velocity = (-3.0 * p0 + 4.0 * p1 - p2) / (2.0 * step_s)
    acceleration = (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) / step_s**2
    return p0.copy(), velocity, acceleration


def tilt_setpoints(acceleration: np.ndarray, yaw: float, gravity: float) -> tuple[float, float]:
    """(roll, pitch), rad, that tilt the thrust to give a horizontal `acceleration` (world, m/s^2) at
    heading `yaw` (ZYX angles: body z = (a_x, a_y, g) / |.|, exactly)."""
    ax, ay, az = (float(v) for v in acceleration)
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left, up = c * ax + s * ay, -s * ax + c * ay, gravity + az  # in the heading frame
    pitch = math.atan2(forward, up)
    roll = math.atan2(-left, math.hypot(forward, up))
    return roll, pitch
