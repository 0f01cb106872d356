"""One flight of the true robot in the full stack: its controller, sensors, recorder and metrics.

The controller the stack flies is built in one place (`make_flight_controller`), from the config and
the fitted model (None for the oracle), by the builder `FLIGHT_CONTROLLERS` names for
`config.controller`: a new kind of controller is a builder registered here, and nowhere else.
`mpc` plans on the model's dynamics; `lqr` is the infinite-horizon LQR on MuJoCo's linearisation
(model `oracle`) or on the least-squares fit (model `lstsq`); `pid` the PID of eqs. (7)-(9) (model
`oracle`: it needs none), so every baseline flies the same initial states through the same stack.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch

from mjlearn import suite
from mjlearn.controllers.lqr import HoverModel, LQRConfig, LQRController, terminal_matrix
from mjlearn.controllers.mpc import MPCController
from mjlearn.controllers.pid import PIDController
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.dynamics import ModelDynamics, make_dynamics
from mjlearn.dynamics.offset import default_window
from mjlearn.errors import ConfigError
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.config import RunConfig
from mjlearn.linearize import hover_linearization
from mjlearn.loop import Controller, run_episode
from mjlearn.objectives import make_objective
from mjlearn.planners import make_planner
from mjlearn.recorder import Recorder
from mjlearn.robots import Robot
from mjlearn.sensors import ObservationModel
from mjlearn.state import STATE_NAMES

FLIGHT_SEED_OFFSET = 10_000  # the evaluation flight's initial state never repeats an exploration episode's


def hover_target(robot: Robot) -> np.ndarray:
    """The position the hover task holds: above the origin at the robot's hover height."""
    return np.array([0.0, 0.0, robot.param("hover_height")])


@dataclasses.dataclass(frozen=True)
class Flight:
    """One MPC flight of the true robot."""

    dataset: Dataset  # what was flown (states, observations, actions)
    metrics: dict  # flight metrics plus MPC statistics
    frames: list  # video frames (empty without video)


def offset_window(config: RunConfig, robot: Robot) -> int | None:
    """The offset-free window the flight uses: None when the correction is off."""
    if not config.offset_free:
        return None
    return config.offset_window or default_window(robot)


def hover_terminal_cost(config: RunConfig, robot: Robot, model) -> np.ndarray | None:
    """The MPC's terminal cost: the LQR cost-to-go of the planning model's own linearisation at hover
    (MuJoCo's for the oracle, finite differences of the fitted model's mean prediction otherwise).
    None when config.terminal_cost is off or the flight is not the hover objective on the 12-state."""
    variables = STATE_NAMES if model is None else tuple(model.variables)
    if not config.terminal_cost or config.objective != "hover" or variables != STATE_NAMES:
        return None
    target = hover_target(robot)
    if model is None:
        hover = HoverModel.from_linearization(hover_linearization(robot))
    else:
        hover = HoverModel.from_dynamics(
            ModelDynamics(model, propagation="mean"), robot, target, config.model
        )
    return terminal_matrix(robot, hover)


def _mpc(config: RunConfig, robot: Robot, model, device: torch.device) -> MPCController:
    """MPC with the config's planner and objective on `model`'s dynamics (the oracle when `model` is
    None), with the hover terminal cost and offset-free on a learned model unless the config turns
    them off."""
    variables = model.variables if model is not None else None
    objective = make_objective(config.objective, robot, variables=variables, target=hover_target(robot))
    terminal = hover_terminal_cost(config, robot, model)
    objective = objective if terminal is None else objective.with_terminal(terminal)
    planner = make_planner(config.planner, robot, **{"seed": config.seed, **dict(config.planner_options)})
    dynamics = make_dynamics(
        config.model if model is None else model,
        robot,
        oracle_threads=config.sim_threads,
        offset_window=None if model is None else offset_window(config, robot),
        seed=config.seed,
    )
    return MPCController(robot, dynamics, planner, objective, observation_key="measured", device=device)


def _lqr(config: RunConfig, robot: Robot, model, device: torch.device) -> LQRController:
    """The LQR on MuJoCo's linearisation at hover (`model` None: the oracle) or on the fitted lstsq model."""
    target = hover_target(robot)
    if model is None:
        hover = HoverModel.from_linearization(hover_linearization(robot))
    else:
        hover = HoverModel.from_delta_model(
            *(t.detach().cpu().numpy() for t in (model.A, model.B, model.c)), robot, target
        )
    lqr = LQRConfig(offset_window=offset_window(config, robot))
    return LQRController(robot, hover, target, lqr, observation_key="measured")


def _pid(config: RunConfig, robot: Robot, model, device: torch.device) -> PIDController:
    """The PID hover controller of eqs. (7)-(9) (`--model oracle`: it needs no model)."""
    return PIDController(robot, target=hover_target(robot), observation_key="measured")


FlightControllerBuilder = Callable[[RunConfig, Robot, object, torch.device], Controller]
FLIGHT_CONTROLLERS: dict[str, FlightControllerBuilder] = {"mpc": _mpc, "lqr": _lqr, "pid": _pid}
LINEAR_MODELS = ("oracle", "lstsq")  # what an LQR can be designed on: MuJoCo's linearisation, the fit


def register_flight_controller(name: str, builder: FlightControllerBuilder) -> None:
    """Add a builder(config, robot, model or None, device) -> Controller under `name`."""
    FLIGHT_CONTROLLERS[name] = builder


def check_flight_controller(config: RunConfig) -> None:
    """Raise ConfigError when the config's controller cannot fly on its model or observations."""
    if config.controller == "pid" and config.model != "oracle":
        raise ConfigError(
            f"--controller pid flies no model: use --model oracle (no exploration, no fit), got {config.model!r}"
        )
    if config.controller != "lqr":
        return
    if config.model not in LINEAR_MODELS:
        raise ConfigError(
            f"--controller lqr needs a linear model: --model oracle (MuJoCo's linearisation at hover) or "
            f"--model lstsq (the least-squares fit), got {config.model!r}"
        )
    observed = ObservationModel(config.obs).variables
    if tuple(observed) != STATE_NAMES:
        raise ConfigError(f"--controller lqr needs the full 12-state (--obs full), got --obs {config.obs!r}")


def make_flight_controller(config: RunConfig, robot: Robot, model, device: torch.device) -> Controller:
    """The controller the stack flies (`FLIGHT_CONTROLLERS[config.controller]`) on `model` (None for the
    oracle), reading the sensors' "measured" observation."""
    return FLIGHT_CONTROLLERS[config.controller](config, robot, model, device)


def fly(config: RunConfig, robot: Robot, model, device: torch.device, video: bool) -> Flight:
    """One flight of the true robot under the config's controller on `model` (None for the oracle)."""
    env = suite.load(
        config.robot,
        config.task,
        task_kwargs={"random": config.seed + FLIGHT_SEED_OFFSET},
        environment_kwargs={"time_limit": config.seconds},
    )
    observer = ObservationModel(config.obs)  # the controller sees what the model was trained on
    controller = make_flight_controller(config, robot, model, device)
    recorder = Recorder(
        DatasetMeta(
            robot=robot.name,
            task=config.task,
            control_dt=robot.control_dt,
            physics_dt=robot.physics_dt,
            variables=observer.variables,
            units=observer.units,
            controller=config.controller,
            controller_config={
                "planner": config.planner,
                "model": config.model,
                "offset_free": config.offset_free,
            },
            observation=observer.config(),
            seed=config.seed,
        )
    )
    callbacks = [recorder]
    if video:
        from mjlearn.render import VideoConfig, VideoRecorder

        camera = VideoRecorder(VideoConfig(config.camera, config.fps, config.width, config.height))
        callbacks.append(camera)
    record = run_episode(env, controller, callbacks, observer=observer, observer_seed=config.seed)
    dataset = recorder.dataset()
    states, _, _ = dataset.episode(0)
    metrics = flight_metrics(robot, config.task, states, record, env.task.target, config.seconds)
    latencies = getattr(controller, "latencies_ms", [])
    metrics["decision_ms_median"] = float(np.median(latencies)) if latencies else 0.0
    if isinstance(controller, MPCController):
        metrics["mpc_ms_median"] = metrics["decision_ms_median"]
        metrics["mpc_fallbacks"] = int(controller.fallbacks)
        metrics["terminal_cost"] = controller.objective.terminal is not None
    return Flight(dataset=dataset, metrics=metrics, frames=list(camera.frames) if video else [])
