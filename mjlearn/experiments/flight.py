"""One flight of the true robot in the full stack: its controller, sensors, recorder and metrics.

The controller the stack flies is built in one place (`make_flight_controller`), from the config, the
fitted model (None for the oracle) and the exploration data, by a builder registered under the
config's `controller` name, so a new kind of controller is added here and nowhere else. Every
flight times each decision the same way (`TimedController`), whatever decides.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import torch

from mjlearn import suite
from mjlearn.controllers.mpc import MPCController
from mjlearn.controllers.policy import Policy, PolicyController
from mjlearn.controllers.timing import TimedController
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.dynamics import make_dynamics
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.config import RunConfig
from mjlearn.loop import Controller, run_episode
from mjlearn.objectives import make_objective
from mjlearn.planners import make_planner
from mjlearn.recorder import Recorder
from mjlearn.robots import Robot
from mjlearn.sensors import ObservationModel

FLIGHT_SEED_OFFSET = 10_000  # the evaluation flight's initial state never repeats an exploration episode's
EXPERT_SEED_STRIDE = 1_000  # a distilled policy's labelling MPCs: planner seed = seed + stride * (slot + 1)


def realtime_factor(control_dt: float, decision_ms: float) -> float | None:
    """Control period / median decision time: >= 1 when decisions keep up with the robot (None when no
    decision time was measured)."""
    return float(control_dt * 1e3 / decision_ms) if decision_ms > 0 else None


def hover_target(robot: Robot) -> np.ndarray:
    """The position the hover task holds: above the origin at the robot's hover height."""
    return np.array([0.0, 0.0, robot.param("hover_height")])


@dataclasses.dataclass(frozen=True)
class Flight:
    """One flight of the true robot."""

    dataset: Dataset  # what was flown (states, observations, actions)
    metrics: dict  # flight metrics plus the controller's statistics
    frames: list  # video frames (empty without video)
    policy: Policy | None = None  # the trained policy that flew (saved as policy.pt), None for MPC


def make_mpc(
    config: RunConfig,
    robot: Robot,
    model,
    device: torch.device,
    observation_key: str = "measured",
    seed: int | None = None,
) -> MPCController:
    """MPC with the config's planner and objective on `model`'s dynamics (the oracle when `model` is
    None), reading `observation_key`; `seed` replaces the planner's seed (default: the config's)."""
    variables = model.variables if model is not None else None
    objective = make_objective(config.objective, robot, variables=variables, target=hover_target(robot))
    planner_seed = config.seed if seed is None else seed
    planner = make_planner(config.planner, robot, **{"seed": planner_seed, **dict(config.planner_options)})
    dynamics = make_dynamics(
        config.model if model is None else model,
        robot,
        oracle_threads=config.sim_threads,
        oracle_physics_steps=config.oracle_physics_steps,
    )
    return MPCController(robot, dynamics, planner, objective, observation_key=observation_key, device=device)


def train_flight_policy(
    config: RunConfig, robot: Robot, model, device: torch.device, data, log=None
) -> Policy:
    """The config's policy (distill or bptt) trained on `model`, starting from the data's states."""
    from mjlearn.planners import planner_config
    from mjlearn.policies import train_policy

    def expert(slot: int) -> MPCController:
        seed = config.seed + EXPERT_SEED_STRIDE * (slot + 1)
        return make_mpc(config, robot, model, device, observation_key="state", seed=seed)

    return train_policy(
        config.controller,
        robot=robot,
        model=model,
        data=data,
        task=config.task,
        objective=make_objective(
            config.objective, robot, variables=model.variables, target=hover_target(robot)
        ),
        expert=expert,
        mpc_horizon=planner_config(config.planner, robot, **dict(config.planner_options)).horizon,
        observation=config.obs,
        target=hover_target(robot),
        options=dict(config.policy_options),
        seed=config.seed,
        log=log,
    )


FlightBuilder = Callable[..., Controller]  # (config, robot, model, device, data, log) -> Controller


def _mpc_builder(config, robot, model, device, data, log) -> Controller:
    return make_mpc(config, robot, model, device)


def _policy_builder(config, robot, model, device, data, log) -> Controller:
    return PolicyController(train_flight_policy(config, robot, model, device, data, log), "measured")


FLIGHT_BUILDERS: dict[str, FlightBuilder] = {
    "mpc": _mpc_builder,
    "distill": _policy_builder,
    "bptt": _policy_builder,
}


def make_flight_controller(
    config: RunConfig, robot: Robot, model, device: torch.device, data: Dataset | None = None, log=None
) -> Controller:
    """The controller the stack flies for `config.controller`, on `model` (None: the oracle), reading
    the sensors' "measured" observation; policies are trained here, on the model, from `data`'s states."""
    return FLIGHT_BUILDERS[config.controller](config, robot, model, device, data, log)


def fly(
    config: RunConfig,
    robot: Robot,
    model,
    device: torch.device,
    video: bool,
    data: Dataset | None = None,
    log=None,
) -> Flight:
    """One flight of the true robot under the config's controller on `model` (None for the oracle)."""
    env = suite.load(
        config.robot,
        config.task,
        task_kwargs={"random": config.seed + FLIGHT_SEED_OFFSET},
        environment_kwargs={"time_limit": config.seconds},
    )
    observer = ObservationModel.for_robot(robot, config.obs, config.noise)  # what the model was trained on
    started = time.perf_counter()
    controller = make_flight_controller(config, robot, model, device, data, log)
    train_s = time.perf_counter() - started
    timed = TimedController(controller)
    recorder = Recorder(
        DatasetMeta(
            robot=robot.name,
            robot_digest=robot.digest,
            robot_file=str(robot.xml_path),
            task=config.task,
            control_dt=robot.control_dt,
            physics_dt=robot.physics_dt,
            variables=observer.variables,
            units=observer.units,
            controller=config.controller,
            controller_config={"planner": config.planner, "model": config.model},
            observation=observer.config(),
            seed=config.seed,
        )
    )
    callbacks = [recorder]
    if video:
        from mjlearn.render import VideoConfig, VideoRecorder

        camera = VideoRecorder(VideoConfig(config.camera, config.fps, config.width, config.height))
        callbacks.append(camera)
    record = run_episode(
        env,
        timed,
        callbacks,
        observer=observer,
        observer_seed=config.seed,
        compute_delay=config.compute_delay,
    )
    dataset = recorder.dataset()
    states, _, _ = dataset.episode(0)
    metrics = flight_metrics(robot, config.task, states, record, env.task.target, config.seconds)
    decision_ms = timed.decision_ms_median if timed.latencies_ms else 0.0
    metrics["controller"] = config.controller
    metrics["decision_ms_median"] = decision_ms
    metrics["realtime_factor"] = realtime_factor(robot.control_dt, decision_ms)
    policy = controller.policy if isinstance(controller, PolicyController) else None
    metrics["policy_train_s"] = train_s if policy is not None else 0.0
    if policy is not None:
        metrics["policy"] = {k: v for k, v in policy.training.items() if k != "seconds"}
    if isinstance(controller, MPCController):
        metrics["mpc_ms_median"] = controller.mpc_ms_median if controller.latencies_ms else 0.0
        metrics["mpc_fallbacks"] = int(controller.fallbacks)
    metrics["control_latency_steps"] = robot.control_latency
    metrics["compute_delay"] = config.compute_delay
    metrics["late_actions"] = int(record.late_actions)
    frames = list(camera.frames) if video else []
    return Flight(dataset=dataset, metrics=metrics, frames=frames, policy=policy)
