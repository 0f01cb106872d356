"""The RL interface's spaces: actions in [-1, 1] around hover, observations inside their physical bounds.

Actions: a in [-1, 1]^4 becomes the thrusts hover + a * half_width, per actuator, half_width =
min(hover - low, high - hover): 0 is the hover thrust and +-1 the ends of the widest band symmetric
about hover that the actuator range holds. Symmetric, so that zero-mean exploration noise (a Gaussian
policy's) is zero-mean in thrust and the robot does not climb or sink on average; the part of the
actuator range outside the band is out of reach of [-1, 1] (the Crazyflie: 0 to 0.132 N of 0 to
0.149 N; the Ionocraft: 78 to 250 uN of 0 to 250 uN). Values outside [-1, 1] are mapped the same way,
and the task clips the thrusts to the actuator range (counted in `info["clipped_actions"]`).

Observations: bounded where physics bounds them, unbounded elsewhere: the position within the flight
box around the target (above the floor), roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2], the
quaternion's components in [-1, 1]; velocities, rates, the IMU's readings and the privileged entries
have no such bound. An episode ends when the robot leaves the box, so only a terminal observation
(or a noisy reading at the box's wall or at yaw +-pi) can lie outside: it is clipped into the bounds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from mjlearn.errors import ConfigError
from mjlearn.robots import Robot

_EULER_LIMITS = np.array([math.pi, math.pi / 2, math.pi])  # |roll|, |pitch|, |yaw| (ZYX Euler angles)


@dataclass(frozen=True, eq=False)
class ThrustScale:
    """Normalised actions -> thrusts: hover + a * half_width (see the module docstring)."""

    hover: np.ndarray  # (nu,) N, the thrust a = 0 gives
    half_width: np.ndarray  # (nu,) N, the thrust offset a = 1 gives

    def __post_init__(self) -> None:
        for name in ("hover", "half_width"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.ndim != 1 or value.size < 1 or not np.all(np.isfinite(value)):
                raise ConfigError(
                    f"thrust scale {name} must be finite numbers, one per actuator, got {value.tolist()}"
                )
            object.__setattr__(self, name, value)
        if self.half_width.shape != self.hover.shape:
            raise ConfigError(
                f"thrust scale: {self.hover.size} hover thrusts but {self.half_width.size} half-widths"
            )
        if not np.all(self.half_width > 0):
            raise ConfigError(
                f"normalised actions need room around hover in every actuator's range: the half-widths "
                f"are {self.half_width.tolist()} N (hover at an end of the range)"
            )

    @classmethod
    def for_robot(cls, robot: Robot) -> ThrustScale:
        """The widest band symmetric about `robot`'s hover thrust inside its actuator ranges.

        Raises ConfigError for a robot that hovers at an end of an actuator's range.
        """
        hover = np.asarray(robot.hover_thrust, dtype=np.float64)
        return cls(hover, np.minimum(hover - robot.ctrl_low, robot.ctrl_high - hover))

    def thrust(self, action: np.ndarray) -> np.ndarray:
        """(nu,) thrusts (N) of normalised action `action`."""
        return self.hover + np.asarray(action, dtype=np.float64) * self.half_width


def rl_observation(flat: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """A flat observation as the RL interface gives it: clipped into `bounds` (low, high), float32."""
    return np.clip(np.asarray(flat, dtype=np.float64), *bounds).astype(np.float32)


def interface_spaces(
    normalized: bool, bounds: tuple[np.ndarray, np.ndarray], robot: Robot
) -> tuple[spaces.Box, spaces.Box]:
    """(observation, action) spaces: thrust-space float64 Boxes (unbounded observations, the actuator
    ranges), or the RL interface's float32 ones (observations in `bounds`, actions in [-1, 1])."""
    if not normalized:
        size = bounds[0].size
        observation = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        low, high = (np.asarray(bound, np.float64) for bound in (robot.ctrl_low, robot.ctrl_high))
        return observation, spaces.Box(low=low, high=high, dtype=np.float64)
    low, high = (bound.astype(np.float32) for bound in bounds)
    return spaces.Box(low, high, dtype=np.float32), spaces.Box(-1.0, 1.0, shape=(robot.nu,), dtype=np.float32)


def entry_bounds(key: str, size: int, robot: Robot, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of one observation entry (`size` values): finite where physics bounds it."""
    low, high = np.full(size, -np.inf), np.full(size, np.inf)
    if key == "state":
        box = np.asarray(robot.params["flight_box"], dtype=np.float64)
        low[0:3], high[0:3] = target - box, target + box
        low[2] = max(low[2], 0.0)  # the floor
        low[6:9], high[6:9] = -_EULER_LIMITS, _EULER_LIMITS
    elif key == "orientation":
        low[:], high[:] = -1.0, 1.0
    return low, high


def observation_bounds(
    keys: Sequence[str], sizes: Mapping[str, int], robot: Robot, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the flat observation of entries `keys` (of `sizes` values each), in order."""
    parts = [entry_bounds(key, sizes[key], robot, np.asarray(target, dtype=np.float64)) for key in keys]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


__all__ = ["ThrustScale", "entry_bounds", "interface_spaces", "observation_bounds", "rl_observation"]
