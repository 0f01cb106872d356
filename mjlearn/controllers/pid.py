"""The PID hover controller of eqs. (7)-(9).

Three discrete PIDs, on altitude, roll and pitch (plus yaw for robots with yaw authority), each
k_p + k_i T_s / (z - 1) + k_d N / (1 + N T_s / (z - 1)) on the error, mapped to thrust changes around
the hover equilibrium by the K vectors of eq. (9); the wrench they make is allocated to the
actuators within their range (`robots.allocation`: for any number of rotors).

With eq. (5)'s rotor layout, eq. (9)'s K_pitch = (1, -1, -1, 1) is the pattern that produces a pure
torque about body x and K_roll = (1, 1, -1, -1) a pure torque about body y: the paper's pitch and
roll names are swapped relative to the ZYX convention used here (roll about x). The K vectors are
therefore derived from the robot's mixer (the thrust pattern that moves one wrench component alone),
and tests check that they are eq. (9)'s up to scale. Default gains are derived from the compiled
model's mass and inertia for closed-loop frequencies placed by the robot's derived settings
(`mjlearn.robots.settings`: a fixed angle per control period, lowered where the actuator lag would
cost too much phase), so doubling the inertia doubles the gains and leaves the loops' bandwidth
where it was placed; any robot gets working gains.

Motor lag. Where the motors lag (a first-order filter, `dyntype="filter"`) and the robot's setting
`pid_lag_compensation` is on (derived: wherever they lag), the thrusts the PIDs ask for are what the
motors should reach by the end of the control step in which the command acts: the controller sends
c = (u - r a) / (1 - r), r the filter's retention over a control step (MuJoCo's linearisation) and a
the thrust the motor will have when c starts acting, known from the commands it sent before (through
the latency's pipeline); c is clipped to the range. Without it a 69 ms motor (crazyflie_real) leaves
the attitude loop 2.7 rad/s of bandwidth where it needs ~7 to hold a randomised airframe's thrust
imbalance.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError, check_positive
from mjlearn.robots import Robot
from mjlearn.robots.settings import DAMPING, FILTER_PER_STEP, INTEGRAL_RATIO, robot_settings
from mjlearn.robots.state import STATE_NAMES, wrap_angle
from mjlearn.sim.linearize import hover_linearization
from mjlearn.sim.loop import observation_key

AXES = ("z", "roll", "pitch", "yaw")
_WRENCH_ROW = {"z": 0, "yaw": 1, "pitch": 2, "roll": 3}  # rows of the mixer [T_z, tau_z, tau_y, tau_x]


@dataclass(frozen=True)
class PIDGains:
    """One loop of eq. (7), acting on error = desired - measured."""

    kp: float  # proportional gain (thruster newtons per unit error)
    ki: float  # integral gain (per unit error-second)
    kd: float  # derivative gain (per unit error-rate)
    n: float  # derivative filter coefficient N (1/s); stable for N * T_s < 2


@dataclass(frozen=True)
class PIDConfig:
    """Closed-loop design targets from which gains are derived; explicit gains override them."""

    # altitude and roll/pitch/yaw natural frequencies in radians per control step; None: the robot's
    # settings (pid_altitude_bandwidth, pid_attitude_bandwidth)
    z_frequency: float | None = None
    attitude_frequency: float | None = None
    damping: float = DAMPING  # damping ratio of every loop
    integral_ratio: float = INTEGRAL_RATIO  # k_i / k_p, in multiples of the loop's natural frequency
    filter_per_step: float = FILTER_PER_STEP  # N * T_s of the derivative filter
    yaw: bool = True  # hold yaw too, when the robot has yaw authority
    gains: tuple[tuple[str, PIDGains], ...] = ()  # explicit gains per axis, e.g. (("z", PIDGains(...)),)

    def __post_init__(self) -> None:
        if not 0 < self.filter_per_step < 2:
            raise ConfigError(
                f"filter_per_step must lie in (0, 2) for a stable filter, got {self.filter_per_step}"
            )
        for name in ("z_frequency", "attitude_frequency", "damping"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_positive("integral_ratio", self.integral_ratio, allow_zero=True)


def thrust_patterns(robot: Robot) -> dict[str, np.ndarray]:
    """K vectors: thrust changes that move one wrench component alone (unit max-norm, eq. 9)."""
    inverse = np.linalg.pinv(robot.mixer)
    patterns = {}
    for axis, row in _WRENCH_ROW.items():
        column = inverse[:, row]
        peak = np.abs(column).max()
        patterns[axis] = column / peak if peak > 0 else column
    return patterns


def derived_gains(robot: Robot, config: PIDConfig) -> dict[str, PIDGains]:
    """Gains placing each loop's poles at the configured frequency and damping, for this robot."""
    dt = robot.control_dt
    patterns = thrust_patterns(robot)
    inertia = {"roll": robot.inertia[0], "pitch": robot.inertia[1], "yaw": robot.inertia[2]}
    settings = robot_settings(robot)
    frequency = {
        "z": settings["pid_altitude_bandwidth"] if config.z_frequency is None else config.z_frequency / dt,
        "attitude": (
            settings["pid_attitude_bandwidth"]
            if config.attitude_frequency is None
            else config.attitude_frequency / dt
        ),
    }
    gains = {}
    for axis in AXES:
        effect = robot.mixer[_WRENCH_ROW[axis]] @ patterns[axis]  # wrench per unit loop output
        if effect == 0.0:
            continue
        omega = float(frequency["z" if axis == "z" else "attitude"])  # rad/s
        plant = robot.mass if axis == "z" else inertia[axis]
        kp = plant * omega**2 / effect
        gains[axis] = PIDGains(
            kp=kp,
            ki=kp * config.integral_ratio * omega,
            kd=plant * 2.0 * config.damping * omega / effect,
            n=config.filter_per_step / dt,
        )
    return gains


class PIDController:
    """Hover at a target: altitude, roll and pitch (and yaw) PIDs around the hover thrust."""

    def __init__(
        self,
        robot: Robot,
        target: np.ndarray | None = None,
        config: PIDConfig = PIDConfig(),
        observation_key: str | None = None,
    ):
        """`observation_key`: the 12-state it reads; None: the episode loop's "estimate" (what the robot's
        sensors give), or "state" in an observation without one (called directly on a state)."""
        self.robot = robot
        self.config = config
        self.target = robot.hover_position.copy() if target is None else np.asarray(target)
        self.key = observation_key
        gains = derived_gains(robot, config)
        gains.update(dict(config.gains))
        if not (config.yaw and robot.has_yaw_authority):
            gains.pop("yaw", None)
        self.gains = gains
        patterns = thrust_patterns(robot)
        self._axes = tuple(gains)
        # eqs. (8)-(9) in wrench space: the hover wrench plus each loop's output along its K vector,
        # made by the robot's allocation (exactly, or as near as the actuator limits allow)
        self._k = robot.mixer @ np.stack([patterns[a] for a in self._axes], axis=1)  # 4 x n_axes
        self._hover_wrench = robot.mixer @ robot.hover_thrust
        self._kp = np.array([gains[a].kp for a in self._axes])
        self._ki = np.array([gains[a].ki for a in self._axes])
        self._kd = np.array([gains[a].kd for a in self._axes])
        self._n = np.array([gains[a].n for a in self._axes])
        self._index = np.array([STATE_NAMES.index(a) for a in self._axes])
        compensate = robot_settings(robot)["pid_lag_compensation"] and np.any(robot.motor_tau > 0)
        self._retention = motor_retention(robot) if compensate else None
        self.reset()

    def reset(self) -> None:
        self._integral = np.zeros(len(self._axes))
        self._derivative = np.zeros(len(self._axes))
        self._last_error: np.ndarray | None = None
        self._thrust = self.robot.hover_thrust.copy()  # the motors' when the next command acts

    def error(self, state: np.ndarray) -> np.ndarray:
        desired = np.zeros(len(self._axes))
        desired[np.array(self._axes) == "z"] = self.target[2]
        error = desired - state[self._index]
        angles = np.array([a != "z" for a in self._axes])
        error[angles] = wrap_angle(error[angles])
        return error

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        dt = self.robot.control_dt
        error = self.error(np.asarray(observation[self.key or observation_key(observation, "estimate")]))
        if self._last_error is None:
            self._last_error = error
        # eq. (7), forward Euler: I[k+1] = I[k] + T_s e[k];  D[k+1] = (1 - N T_s) D[k] + N (e[k+1] - e[k])
        self._derivative = (1.0 - self._n * dt) * self._derivative + self._n * (error - self._last_error)
        self._last_error = error
        output = self._kp * error + self._ki * self._integral + self._kd * self._derivative
        action, exact = self.robot.allocation.solve(self._hover_wrench + self._k @ output)
        if exact:  # anti-windup: integrate only while the limits do not bind
            self._integral = self._integral + dt * error
        if self._retention is not None:  # the module docstring's "Motor lag"
            r = self._retention
            action = self.robot.clip((action - r * self._thrust) / (1.0 - r))
            self._thrust = r * self._thrust + (1.0 - r) * action
        return action


def motor_retention(robot: Robot) -> np.ndarray:
    """(nu,) the share of each motor's thrust offset left after one control step of its first-order
    filter (MuJoCo's own, from its hover linearisation); 0 for an actuator without lag."""
    lin = hover_linearization(robot)
    retention = np.zeros(robot.nu)
    lagging = np.flatnonzero(robot.motor_tau > 0)
    block = lin.A[12 : 12 + lin.lagged, 12 : 12 + lin.lagged]
    retention[lagging] = np.diag(block)
    return retention
