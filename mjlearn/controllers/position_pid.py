"""The cascaded position PID (`--controller position-pid`): position -> attitude and thrust set-points.

As the Crazyflie firmware's and gym-pybullet-drones' DSL PID: an outer loop turns the world-frame
position and velocity errors into a desired acceleration, a = a_ref + k_p e_p + k_d e_v + k_i int e_p
(a_ref, the reference's acceleration, is the feedforward), and the acceleration into the roll and
pitch that tilt the thrust to make it (`tilt_setpoints`, at the robot's current heading); the
altitude, roll, pitch and yaw PIDs of eqs. (7)-(9) (`PIDController`) then hold z, those angles and
yaw 0; an integral of the altitude error moves the altitude set-point (the inner altitude loop's own
integral is slow, and a payload would sag it). The outer loop's natural frequency is a fraction of the attitude loop's (OUTER_RATIO), so the
cascade's loops stay apart; on a robot without yaw authority the tilt is taken at the yaw it drifts
to. On a tracking task it follows the observation's `reference` (its position, velocity and
acceleration now: `feedforward`); elsewhere it holds its target.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mjlearn.controllers.pid import PIDConfig, PIDController, thrust_patterns
from mjlearn.robots import Robot
from mjlearn.robots import state as state_lib
from mjlearn.sim.loop import REFERENCE, observation_key
from mjlearn.suite.references import feedforward, tilt_setpoints

OUTER_RATIO = 0.25  # the position loop's natural frequency per unit attitude-loop frequency
INTEGRAL_RATIO = 0.1  # k_i / k_p of the position loop, in multiples of its natural frequency
ALTITUDE_INTEGRAL_RATIO = 0.5  # the altitude set-point's integral rate, per unit outer-loop frequency
TILT_LIMIT_FRACTION = 0.5  # the set-points stay within this fraction of the task's tilt limit
_ROLL_ROW = 3  # tau_x among the mixer's rows [T_z, tau_z, tau_y, tau_x]


class PositionPIDController(PIDController):
    """Hold or track a position: the outer loop sets the inner PIDs' roll and pitch set-points."""

    def __init__(
        self,
        robot: Robot,
        target: np.ndarray | None = None,
        config: PIDConfig = PIDConfig(),
        observation_key: str | None = None,
    ):
        super().__init__(robot, target, config, observation_key)
        omega = OUTER_RATIO * self.attitude_frequency()
        self.kp, self.kd, self.ki = omega**2, 2.0 * config.damping * omega, INTEGRAL_RATIO * omega**3
        self.kz = ALTITUDE_INTEGRAL_RATIO * omega  # 1/s: the altitude set-point moves by kz int e_z
        self.max_tilt = TILT_LIMIT_FRACTION * robot.param("tilt_limit")

    def attitude_frequency(self) -> float:
        """rad/s: the roll loop's natural frequency, sqrt(k_p x torque per unit output / inertia)."""
        effect = self.robot.mixer[_ROLL_ROW] @ thrust_patterns(self.robot)["roll"]
        return float(np.sqrt(self.gains["roll"].kp * effect / self.robot.inertia[0]))

    def reset(self) -> None:
        super().reset()
        self._position_integral = np.zeros(2)
        self._altitude_integral = 0.0
        self._setpoint = np.zeros(len(self._axes))

    def error(self, state: np.ndarray) -> np.ndarray:
        """The inner loops' errors from their set-points (altitude, the outer loop's roll and pitch)."""
        error = self._setpoint - state[self._index]
        angles = np.array([a != "z" for a in self._axes])
        error[angles] = state_lib.wrap_angle(error[angles])
        return error

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        state = np.asarray(observation[self.key or observation_key(observation, "estimate")], dtype=float)
        reference = observation.get(REFERENCE)
        if reference is None:
            position, velocity, acceleration = self.target, np.zeros(3), np.zeros(3)
        else:
            position, velocity, acceleration = feedforward(reference, self.robot.control_dt)
        self._setpoint = self._setpoints(state, position, velocity, acceleration)
        return super().act(observation)

    def _setpoints(
        self, state: np.ndarray, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray
    ) -> np.ndarray:
        """The inner loops' set-points: the reference altitude and the tilt the outer loop asks for."""
        _, qvel = state_lib.qpos_qvel_from_state(state)
        error_p, error_v = position[:2] - state[0:2], velocity[:2] - qvel[0:2]  # world frame
        wanted = acceleration[:2] + self.kp * error_p + self.kd * error_v + self.ki * self._position_integral
        yaw = float(state[8])
        roll, pitch = tilt_setpoints(np.array([*wanted, 0.0]), yaw, self.robot.gravity)
        tilt = float(np.hypot(roll, pitch))
        if tilt > self.max_tilt:
            roll, pitch = roll * self.max_tilt / tilt, pitch * self.max_tilt / tilt
        else:  # anti-windup: integrate only while the tilt is not at its limit
            self._position_integral += self.robot.control_dt * error_p
        self._altitude_integral += self.robot.control_dt * float(position[2] - state[2])
        altitude = float(position[2]) + self.kz * self._altitude_integral
        values = {"z": altitude, "roll": roll, "pitch": pitch, "yaw": 0.0}
        return np.array([values[a] for a in self._axes])
