"""Disturbances of the `disturb` task: wind as a drag force, a push, a payload added mid-flight.

Everything acts through MuJoCo's `xfrc_applied` on the robot's free body (a world-frame force at its
centre of mass) except the payload, which raises the body's mass, so the planner's model never hears
of them unless it learns them. The wind is a constant mean plus Ornstein-Uhlenbeck gusts (exact
discretisation at the control step); it acts as quadratic drag on the air speed,
F = 1/2 rho C_d A |w - v| (w - v), held over a control step, so bounded by m |w - v| / dt (what
brings the body to the wind's speed in one step; only a body far faster than any flight meets it). The push is an impulse J spread over the one control step that
holds its time. Defaults scale with the robot: speeds by sqrt(size / Crazyflie size) (equal Froude
number), the frontal area as (2 size)^2, the push as a velocity change, the payload as a mass fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError, check_positive
from mjlearn.robots import Robot
from mjlearn.suite.references import CRAZYFLIE_SIZE_M

AIR_DENSITY = 1.204  # kg/m^3, dry air at 20 C
DRAG_COEFFICIENT = 1.0  # a bluff body's
CRAZYFLIE_WIND_MPS = 1.0  # the mean wind at the Crazyflie's size
GUST_FRACTION = 0.25  # gust standard deviation per unit mean wind
GUST_TIME_S = 0.5  # gust correlation time at the Crazyflie's size (scales by sqrt(size))
PUSH_SPEED_MPS = 0.5  # the push's velocity change at the Crazyflie's size
PUSH_WINDOW = (0.25, 0.45)  # the push lands at a uniform time in this fraction of the episode
PAYLOAD_FRACTION = 0.1  # mass added, per unit robot mass
PAYLOAD_AT = 0.7  # fraction of the episode at which it is added


@dataclass(frozen=True)
class DragModel:
    """Quadratic drag on the air speed (the wind's velocity minus the body's)."""

    area: float  # m^2, frontal area
    coefficient: float = DRAG_COEFFICIENT
    density: float = AIR_DENSITY

    def __post_init__(self) -> None:
        for name in ("area", "coefficient", "density"):
            check_positive(f"drag {name}", getattr(self, name))

    def force(self, air_velocity: np.ndarray) -> np.ndarray:
        """(3,) N: the force of air moving at `air_velocity` (wind minus body velocity, m/s)."""
        air = np.asarray(air_velocity, dtype=float)
        return 0.5 * self.density * self.coefficient * self.area * np.linalg.norm(air) * air


@dataclass(frozen=True)
class DisturbanceConfig:
    """What the disturb task does (see `for_robot` for the defaults)."""

    wind: tuple[float, float, float]  # m/s, mean wind in the world frame
    gust_std: float  # m/s per axis, the gusts' stationary standard deviation (0: none)
    gust_time: float  # s, their correlation time
    drag: DragModel
    push_speed: float  # m/s, the push's velocity change (0: no push)
    push_window: tuple[float, float]  # s, the push lands at a uniform time in this interval
    payload_fraction: float  # mass added, per unit mass (0: none)
    payload_time: float  # s

    def __post_init__(self) -> None:
        if len(self.wind) != 3 or not all(math.isfinite(v) for v in self.wind):
            raise ConfigError(f"wind must be a finite (x, y, z) in m/s, got {self.wind!r}")
        check_positive("gust std", self.gust_std, allow_zero=True)
        check_positive("gust time", self.gust_time)
        check_positive("push speed", self.push_speed, allow_zero=True)
        low, high = self.push_window
        if not (0 <= low <= high and math.isfinite(high)):
            raise ConfigError(f"push window must be 0 <= start <= end seconds, got {self.push_window!r}")
        check_positive("payload fraction", self.payload_fraction, allow_zero=True)
        check_positive("payload time", self.payload_time, allow_zero=True)

    @classmethod
    def for_robot(cls, robot: Robot, wind: float | None = None, **options) -> DisturbanceConfig:
        """Defaults scaled to `robot` (module docstring); `wind` the mean speed along +x, m/s."""
        scale = math.sqrt(robot.size / CRAZYFLIE_SIZE_M)
        speed = CRAZYFLIE_WIND_MPS * scale if wind is None else float(wind)
        seconds = robot.param("episode_seconds")
        defaults = {
            "wind": (speed, 0.0, 0.0),
            "gust_std": GUST_FRACTION * abs(speed),
            "gust_time": GUST_TIME_S * scale,
            "drag": DragModel(area=(2.0 * robot.size) ** 2),
            "push_speed": PUSH_SPEED_MPS * scale,
            "push_window": (PUSH_WINDOW[0] * seconds, PUSH_WINDOW[1] * seconds),
            "payload_fraction": PAYLOAD_FRACTION,
            "payload_time": PAYLOAD_AT * seconds,
        }
        unknown = sorted(set(options) - set(defaults))
        if unknown:
            raise ConfigError(f"unknown disturbance options {unknown}: expected among {sorted(defaults)}")
        return cls(**{**defaults, **options})


class Disturbances:
    """One episode's disturbances: `start` draws the push and resets the gusts; `apply` sets the force
    (and the payload's mass) for the control step starting at time t."""

    def __init__(self, config: DisturbanceConfig, robot: Robot):
        self.config, self.robot = config, robot
        self.push_time = math.inf
        self.push_impulse = np.zeros(3)
        self.pushes = 0  # control steps the push acted in this episode (0 or 1)
        self.gust = np.zeros(3)
        self._base_mass: np.ndarray | None = None
        self._bodies: np.ndarray | None = None

    def start(self, rng: np.random.RandomState, model, body: int, bodies: np.ndarray) -> None:
        """A new episode: the push's time and direction drawn from `rng`, a stationary gust, the mass as
        the episode began (after any physics draw)."""
        c = self.config
        self.push_time = float(rng.uniform(*c.push_window))
        heading = rng.uniform(0.0, 2.0 * math.pi)
        self.push_impulse = (
            self.robot.mass * c.push_speed * np.array([math.cos(heading), math.sin(heading), 0.0])
        )
        self.gust = rng.normal(0.0, c.gust_std, 3) if c.gust_std > 0 else np.zeros(3)
        self.pushes = 0
        self._body, self._bodies = body, bodies
        self._base_mass = model.body_mass[bodies].copy()

    def wind(self, rng: np.random.RandomState, dt: float) -> np.ndarray:
        """(3,) the wind velocity for the next `dt` seconds: the mean plus the gust, stepped once."""
        c = self.config
        if c.gust_std > 0:
            decay = math.exp(-dt / c.gust_time)
            self.gust = decay * self.gust + c.gust_std * math.sqrt(1 - decay * decay) * rng.normal(size=3)
        return np.asarray(c.wind) + self.gust

    def apply(self, rng: np.random.RandomState, model, data, t: float, dt: float) -> np.ndarray:
        """Set the body's applied force for the control step [t, t + dt) and return it (N, world)."""
        air = self.wind(rng, dt) - data.qvel[0:3]
        force = self.config.drag.force(air)
        limit = self.robot.mass * float(np.linalg.norm(air)) / dt  # held over the step, drag would
        magnitude = float(np.linalg.norm(force))  # overshoot the wind's speed at a huge air speed
        if magnitude > limit:
            force = force * (limit / magnitude)
        if t <= self.push_time < t + dt:
            force = force + self.push_impulse / dt
            self.pushes += 1
        data.xfrc_applied[self._body, 0:3] = force
        loaded = self.config.payload_fraction > 0 and t + 0.5 * dt >= self.config.payload_time
        model.body_mass[self._bodies] = self._base_mass * (1.0 + self.config.payload_fraction * loaded)
        return force

    def restore(self, model) -> None:
        """The mass as the episode began (before the next episode's physics draw)."""
        if self._base_mass is not None:
            model.body_mass[self._bodies] = self._base_mass
