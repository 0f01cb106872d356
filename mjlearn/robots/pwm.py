"""Motor commands of real robots: what a PWM map is, and which MJCF rotor each logged motor drives.

A real flight log records what the flight computer sent the motors (16-bit PWM duty cycles on the
Crazyflie 2.x), not thrusts in newtons. A `PwmMap` says, for one airframe, the command range, where
each logged motor sits in the body frame (x forward, y left, z up) and, where one is published, the
per-motor static thrust curve f(p) = a2 p^2 + a1 p + a0 (N). The maps themselves belong to the log
format that records them: `mjlearn.data.lambert_sas.AIRFRAMES` names the airframe file each applies to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError


@dataclass(frozen=True)
class PwmMap:
    """A robot's motor commands: range, layout and (if published) the thrust curve."""

    robot: str  # the airframe's name: the stem of the MJCF file it applies to
    low: float  # lowest command
    high: float  # highest command
    motor_xy: (
        tuple[tuple[int, int], ...] | None
    )  # signs of (x, y) of each logged motor's rotor; None: unknown
    thrust: tuple[float, float, float] | None  # (a2, a1, a0) of f(p) in N per motor; None: none published
    source: str  # where the numbers come from

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ConfigError(f"{self.robot}: PWM range must have low < high, got {self.low}, {self.high}")
        if self.motor_xy is not None and len(self.motor_xy) != 4:
            raise ConfigError(f"{self.robot}: motor_xy must place 4 motors, got {self.motor_xy!r}")

    def thrust_newtons(self, pwm: np.ndarray, curvature: float = 0.0) -> np.ndarray:
        """Per-motor static thrust (N) for commands `pwm` (any shape), the quadratic term times
        (1 + `curvature`) (a calibrated twin's, mjlearn calibrate). Raises ConfigError without a map."""
        if self.thrust is None:
            raise ConfigError(
                f"no published PWM-to-thrust map for the {self.robot}: its PWM data cannot be turned "
                "into thrusts"
            )
        a2, a1, a0 = self.thrust
        p = np.asarray(pwm, dtype=np.float64)
        return a2 * (1.0 + curvature) * p * p + a1 * p + a0


def airframe(robot: str) -> str:
    """The airframe a robot name flies (a realistic variant's is its ideal robot's: crazyflie_real ->
    crazyflie; a calibrated twin's, crazyflie_twin, too), which sets its PWM map and its firmware's conventions."""
    return robot.removesuffix("_twin").removesuffix("_real")


def rotor_quadrants(model) -> list[tuple[int, int]]:
    """Signs of (x, y) of each actuator's site in the body frame: where each rotor sits."""
    return [
        tuple(int(v) for v in np.sign(model.site_pos[model.actuator_trnid[i, 0], :2]))
        for i in range(model.nu)
    ]


def motor_order(pwm: PwmMap, rotor_xy: list[tuple[int, int]]) -> list[int]:
    """The actuator each logged motor drives: the rotor whose site lies in that motor's quadrant.
    Raises ConfigError for a map without a known layout or an MJCF whose rotors sit elsewhere."""
    if pwm.motor_xy is None:
        raise ConfigError(f"the {pwm.robot}'s motor layout is unknown: its PWM columns cannot be mapped")
    missing = [m + 1 for m, xy in enumerate(pwm.motor_xy) if xy not in rotor_xy]
    if missing:
        raise ConfigError(f"no MJCF rotor of the {pwm.robot} sits where logged motor(s) {missing} do")
    return [rotor_xy.index(xy) for xy in pwm.motor_xy]
