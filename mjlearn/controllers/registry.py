"""The one registry of controllers by name: what `collect`, `mjlearn rollout` and the stack's exploration use.

`lqr` is the LQR on MuJoCo's linearisation at hover, a baseline to fly, not to explore with.

A factory takes (robot, target, sigma, seed): `target` the world position to hold (None: the robot's
hover point), `sigma` the exploration noise in newtons (None: the robot's `exploration_sigma`),
`seed` the controller's random stream. Controllers that ignore their observations (`OPEN_LOOP`)
also draw whole episodes at once, which the batched collection path uses.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjlearn.controllers.exploration import PIDNoiseController, RandomController, UniformController
from mjlearn.controllers.lqr import HoverModel, LQRController
from mjlearn.controllers.pid import PIDController
from mjlearn.errors import UnknownNameError
from mjlearn.linearize import hover_linearization
from mjlearn.loop import Controller
from mjlearn.robots import Robot

ControllerFactory = Callable[[Robot, "np.ndarray | None", "float | None", int], Controller]

CONTROLLERS: dict[str, ControllerFactory] = {
    "pid": lambda robot, target, sigma, seed: PIDController(robot, target=target),
    "random": lambda robot, target, sigma, seed: RandomController(robot, sigma, seed),
    "pid-noise": lambda robot, target, sigma, seed: PIDNoiseController(robot, sigma, seed, target=target),
    "uniform": lambda robot, target, sigma, seed: UniformController(robot, sigma, seed),
    "lqr": lambda robot, target, sigma, seed: LQRController(
        robot, HoverModel.from_linearization(hover_linearization(robot)), target=target
    ),  # the infinite-horizon LQR on MuJoCo's linearisation at hover (mjlearn.controllers.lqr)
}
EXPLORATION = ("random", "pid-noise", "uniform", "pid")  # what gathers training data
OPEN_LOOP = ("random", "uniform")  # controllers that ignore observations (the batched path can run them)


def register_controller(name: str, factory: ControllerFactory) -> None:
    """Add a controller factory(robot, target, sigma, seed) -> Controller under `name`."""
    CONTROLLERS[name] = factory


def make_controller(
    name: str, robot: Robot, *, target: np.ndarray | None = None, sigma: float | None = None, seed: int = 0
) -> Controller:
    """The controller called `name` for `robot`. Raises UnknownNameError for an unregistered name and
    ConfigError for a bad sigma."""
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, CONTROLLERS)
    return CONTROLLERS[name](robot, target, sigma, seed)
