"""Exploration controllers that gather training data, and the registry that names them.

`random` is the paper's exploration ("bubbling", section II.C): hover thrust plus N(0, sigma_u) per
actuator, clipped to range and held for one control step (sigma_u in newtons, scaled per actuator by
`Robot.command_scale` for actuators that are not rotor thrusts). `pid-noise` adds the same noise to a weak
PID hover controller, which keeps the robot aloft for longer and so explores further (Fig. 4).
`uniform` draws thrusts uniformly over the actuator range. Every controller owns a seeded numpy
Generator; `reset()` keeps its stream going, so a fresh controller per seed gives fresh noise.
They are made by name through `mjlearn.controllers.registry`.

The PID of `pid-noise` flies on what the robot's sensors give (the episode loop's `estimate`: on a
realistic variant motion-capture noise and the attitude filter's error), never the true state: the
exploration a learned model is trained on is flown as the robot could fly it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mjlearn.controllers.pid import PIDController
from mjlearn.errors import ConfigError
from mjlearn.robots import Robot


class _Exploration:
    """Shared parts: the robot, the noise scale and the seeded generator."""

    def __init__(self, robot: Robot, sigma: float | None = None, seed: int = 0):
        sigma = robot.param("exploration_sigma") if sigma is None else float(sigma)
        if not (np.isfinite(sigma) and sigma >= 0):
            raise ConfigError(f"exploration sigma_u must be a finite number of newtons >= 0, got {sigma!r}")
        self.robot = robot
        self.sigma = sigma  # newtons, std of the thrust noise per actuator
        self.scale = robot.command_scale  # 1 per rotor; commands per thrust-equivalent newton otherwise
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass


class _OpenLoop(_Exploration):
    """Exploration that ignores observations, so a whole episode's actions can be drawn at once."""

    def _draw(self, shape) -> np.ndarray:
        raise NotImplementedError

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.robot.clip(self._draw(len(self.robot.actuators)))

    def open_loop(self, steps: int) -> np.ndarray:
        """The next `steps` actions at once (steps x 4): the same draws `act` would make in turn."""
        return self.robot.clip(self._draw((steps, len(self.robot.actuators))))


class RandomController(_OpenLoop):
    """u = u_hover + N(0, sigma_u) per actuator, clipped to the actuator range."""

    def _draw(self, shape) -> np.ndarray:
        return self.robot.hover_thrust + self.rng.normal(0.0, self.sigma, shape) * self.scale


class UniformController(_OpenLoop):
    """Thrusts uniform over the actuator range (sigma unused): the widest open-loop exploration."""

    def _draw(self, shape) -> np.ndarray:
        return self.rng.uniform(self.robot.ctrl_low, self.robot.ctrl_high, shape)


class PIDNoiseController(_Exploration):
    """The PID hover controller of eqs. (7)-(9) plus N(0, sigma_u) thrust noise, clipped to range."""

    def __init__(
        self, robot: Robot, sigma: float | None = None, seed: int = 0, target: np.ndarray | None = None
    ):
        super().__init__(robot, sigma, seed)
        self.pid = PIDController(robot, target=target)  # in a flight: the loop's "estimate"

    def reset(self) -> None:
        self.pid.reset()

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        noise = self.rng.normal(0.0, self.sigma, len(self.robot.actuators)) * self.scale
        return self.robot.clip(self.pid.act(observation) + noise)
