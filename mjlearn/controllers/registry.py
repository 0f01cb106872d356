"""The one registry of controllers by name: what `collect`, `mjlearn rollout`, the stack's exploration
and (`FLIGHT_BUILDERS`) a run's flights use.

`lqr` is the LQR on MuJoCo's linearisation at hover, a baseline to fly, not to explore with. In a
flight every controller reads what the robot's sensors give (`mjlearn.sim.loop.controller_view`): the
feedback laws (`pid`, `pid-noise`, `lqr`) the loop's `estimate` (the 12-state as the sensors give
it), a policy the `measured` reading it was trained on.

A factory takes (robot, target, sigma, seed): `target` the world position to hold (None: the robot's
hover point), `sigma` the exploration noise in newtons (None: the robot's `exploration_sigma`),
`seed` the controller's random stream. Controllers that ignore their observations (`OPEN_LOOP`)
also draw whole episodes at once, which the batched collection path uses. Controllers read from a
file (`FILE_CONTROLLERS`: a trained policy.pt, or a stable-baselines3 .zip for `sb3`) take its path
as `path`.

The controllers a run flies (`mjlearn run/study/compare --controller`, `FLIGHT_BUILDERS`) are built
from the run's config and fitted model: an MPC on the model, a policy trained on it, the LQR designed
on it. Building them needs the layers above this one (mpc, policies, experiments), so
`mjlearn.experiments.flight` registers each with `register_flight_controller`, and
`flight_builder(name)` is the one lookup (`experiments.flight.make_flight_controller` calls it).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from mjlearn.controllers.exploration import PIDNoiseController, RandomController, UniformController
from mjlearn.controllers.lqr import HoverModel, LQRController
from mjlearn.controllers.pid import PIDController
from mjlearn.controllers.policy import PolicyController
from mjlearn.controllers.policy_file import load_policy
from mjlearn.controllers.position_pid import PositionPIDController
from mjlearn.errors import ConfigError, EnvironmentIOError, UnknownNameError
from mjlearn.robots import Robot
from mjlearn.sim.linearize import hover_linearization
from mjlearn.sim.loop import Controller

ControllerFactory = Callable[[Robot, "np.ndarray | None", "float | None", int], Controller]

CONTROLLERS: dict[str, ControllerFactory] = {
    "pid": lambda robot, target, sigma, seed: PIDController(robot, target=target),
    "position-pid": lambda robot, target, sigma, seed: PositionPIDController(robot, target=target),
    "random": lambda robot, target, sigma, seed: RandomController(robot, sigma, seed),
    "pid-noise": lambda robot, target, sigma, seed: PIDNoiseController(robot, sigma, seed, target=target),
    "uniform": lambda robot, target, sigma, seed: UniformController(robot, sigma, seed),
    "lqr": lambda robot, target, sigma, seed: LQRController(
        robot, HoverModel.from_linearization(hover_linearization(robot)), target=target
    ),  # the infinite-horizon LQR on MuJoCo's linearisation at hover (mjlearn.controllers.lqr)
}
EXPLORATION = ("random", "pid-noise", "uniform", "pid")  # what gathers training data
OPEN_LOOP = ("random", "uniform")  # controllers that ignore observations (the batched path can run them)
FileControllerFactory = Callable[[str | os.PathLike[str], Robot], Controller]
# A policy reads the sensors' "measured" observation: fly it with ObservationModel(policy.observation).
FILE_CONTROLLERS: dict[str, FileControllerFactory] = {
    "policy": lambda path, robot: PolicyController(load_policy(path, robot), observation_key="measured"),
    "sb3": lambda path, robot: _sb3_controller(path, robot),  # a stable-baselines3 .zip (controllers.sb3)
}

# (config, robot, model, device, data, log) -> Controller: a RunConfig, the true Robot, the fitted model
# (None: the oracle), the torch device, the run's dataset and a progress log (mjlearn.experiments.flight)
FlightBuilder = Callable[..., Controller]
FLIGHT_BUILDERS: dict[str, FlightBuilder] = {}  # filled by mjlearn.experiments.flight


def _sb3_controller(path: str | os.PathLike[str], robot: Robot) -> Controller:
    """The sb3 controller, imported only when flown (it needs the gym extra, not stable-baselines3)."""
    try:
        from mjlearn.controllers.sb3 import SB3Controller, load_sb3
    except ImportError as error:
        raise EnvironmentIOError(
            f'--controller sb3 needs the gym extra: pip install "mjlearn[gym]" ({error})'
        ) from None
    return SB3Controller(load_sb3(path, robot), robot)


def register_controller(name: str, factory: ControllerFactory) -> None:
    """Add a controller factory(robot, target, sigma, seed) -> Controller under `name`."""
    CONTROLLERS[name] = factory


def register_flight_controller(name: str, builder: FlightBuilder) -> None:
    """Add the builder of flight controller `name` (what `--controller name` flies in a run)."""
    FLIGHT_BUILDERS[name] = builder


def flight_builder(name: str) -> FlightBuilder:
    """The builder of flight controller `name`. Raises UnknownNameError for an unregistered one."""
    if name not in FLIGHT_BUILDERS:
        raise UnknownNameError("flight controller", name, list(FLIGHT_BUILDERS))
    return FLIGHT_BUILDERS[name]


def make_controller(
    name: str,
    robot: Robot,
    *,
    target: np.ndarray | None = None,
    sigma: float | None = None,
    seed: int = 0,
    path: str | os.PathLike[str] | None = None,
) -> Controller:
    """The controller called `name` for `robot` (read from `path` for FILE_CONTROLLERS).

    Raises UnknownNameError for an unregistered name, ConfigError for a bad sigma or a file
    controller without a path, and PolicyFileError for a policy file that does not fit the robot.
    """
    if name in FILE_CONTROLLERS:
        if path is None:
            raise ConfigError(f"controller {name!r} is read from a file: give its path (--policy FILE)")
        return FILE_CONTROLLERS[name](path, robot)
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, [*CONTROLLERS, *FILE_CONTROLLERS])
    if path is not None:
        raise ConfigError(f"controller {name!r} reads no file, got {str(path)!r}")
    return CONTROLLERS[name](robot, target, sigma, seed)
