"""Motor commands of real robots: PWM ranges, motor layouts and published PWM-to-thrust maps.

A real flight log records what the flight computer sent the motors (16-bit PWM duty cycles on the
Crazyflie 2.x), not thrusts in newtons. A `PwmMap` says, per robot, the command range, where each
logged motor sits in the body frame (x forward, y left, z up) and, where one is published, the
per-motor static thrust curve f(p) = a2 p^2 + a1 p + a0 (N).

Crazyflie 2.0 (`CRAZYFLIE`):
- Thrust: J. Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", BSc thesis,
  ETH Zurich (IDSC), 2015: a2 = 2.130295e-11, a1 = 1.032633e-6, a0 = 5.484560e-4, p the 16-bit
  command 0..65535. Checked against Bitcraze's own thrust-stand table (their "PWM to thrust" page,
  2015, 3.7-4.0 V): the map gives 23.4 g for the whole robot at 50 % against 24.4 g measured, and
  58.9 g at 93.75 % against the 57 g measured maximum. At 65535 it gives 0.160 N per motor, above
  the MJCF's actuator limit of 0.149 N (cf2x's kf * max_rpm^2).
- Motors: M1 front right, M2 back right, M3 back left, M4 front left (Bitcraze's layout); the
  signs of the roll, pitch and yaw accelerations each motor causes in the shared real log agree
  (docs/real-data.md), and M1 / M3 turn the body clockwise seen from above (negative yaw torque).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError, UnknownNameError


@dataclass(frozen=True)
class PwmMap:
    """A robot's motor commands: range, layout and (if published) the thrust curve."""

    robot: str  # robot name (its MJCF file stem)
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

    def thrust_newtons(self, pwm: np.ndarray) -> np.ndarray:
        """Per-motor static thrust (N) for commands `pwm` (any shape). Raises ConfigError without a map."""
        if self.thrust is None:
            raise ConfigError(
                f"no published PWM-to-thrust map for the {self.robot}: its PWM data cannot be turned "
                "into thrusts"
            )
        a2, a1, a0 = self.thrust
        p = np.asarray(pwm, dtype=np.float64)
        return a2 * p * p + a1 * p + a0


CRAZYFLIE = PwmMap(
    robot="crazyflie",
    low=0.0,
    high=65535.0,
    motor_xy=((1, -1), (-1, -1), (-1, 1), (1, 1)),
    thrust=(2.130295e-11, 1.032633e-6, 5.484560e-4),
    source="Förster 2015, System Identification of the Crazyflie 2.0 Nano Quadrocopter (ETH Zurich)",
)
IONOCRAFT = PwmMap(
    robot="ionocraft",
    low=0.0,
    high=3000.0,
    motor_xy=None,
    thrust=None,
    source="the Ionocraft log's own command range (Lambert et al.); no thrust map is published",
)
PWM_MAPS: dict[str, PwmMap] = {m.robot: m for m in (CRAZYFLIE, IONOCRAFT)}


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


def motor_order(robot: str, rotor_xy: list[tuple[int, int]]) -> list[int]:
    """The actuator each logged motor drives: the rotor whose site lies in that motor's quadrant.
    Raises ConfigError for a robot without a known layout or an MJCF whose rotors sit elsewhere."""
    layout = pwm_map(robot).motor_xy
    if layout is None:
        raise ConfigError(f"the {robot}'s motor layout is unknown: its PWM columns cannot be mapped")
    missing = [m + 1 for m, xy in enumerate(layout) if xy not in rotor_xy]
    if missing:
        raise ConfigError(f"no MJCF rotor of the {robot} sits where logged motor(s) {missing} do")
    return [rotor_xy.index(xy) for xy in layout]


def pwm_map(robot: str) -> PwmMap:
    """The PWM map of `robot`'s airframe (UnknownNameError for a robot without one)."""
    known = PWM_MAPS.get(airframe(robot))
    if known is None:
        raise UnknownNameError("robot with a known PWM range", robot, PWM_MAPS)
    return known
