"""One flight of the true robot in the full stack: its controller, sensors, recorder and metrics.

The controller the stack flies is built in one place (`make_flight_controller`), from the config and
the fitted model (None for the oracle), so a new kind of controller is added here and nowhere else.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from mjlearn import suite
from mjlearn.controllers.mpc import MPCController
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.dynamics import make_dynamics
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.config import RunConfig
from mjlearn.loop import run_episode
from mjlearn.objectives import make_objective
from mjlearn.planners import make_planner
from mjlearn.recorder import Recorder
from mjlearn.robots import Robot
from mjlearn.sensors import ObservationModel

FLIGHT_SEED_OFFSET = 10_000  # the evaluation flight's initial state never repeats an exploration episode's


def realtime_factor(control_dt: float, decision_ms: float) -> float | None:
    """Control period / median decision time: >= 1 when decisions keep up with the robot (None when no
    decision time was measured)."""
    return float(control_dt * 1e3 / decision_ms) if decision_ms > 0 else None


def hover_target(robot: Robot) -> np.ndarray:
    """The position the hover task holds: above the origin at the robot's hover height."""
    return np.array([0.0, 0.0, robot.param("hover_height")])


@dataclasses.dataclass(frozen=True)
class Flight:
    """One MPC flight of the true robot."""

    dataset: Dataset  # what was flown (states, observations, actions)
    metrics: dict  # flight metrics plus MPC statistics
    frames: list  # video frames (empty without video)


def make_flight_controller(config: RunConfig, robot: Robot, model, device: torch.device) -> MPCController:
    """The controller the stack flies: MPC with the config's planner and objective on `model`'s dynamics
    (the oracle when `model` is None), reading the sensors' "measured" observation."""
    variables = model.variables if model is not None else None
    objective = make_objective(config.objective, robot, variables=variables, target=hover_target(robot))
    planner = make_planner(config.planner, robot, **{"seed": config.seed, **dict(config.planner_options)})
    dynamics = make_dynamics(
        config.model if model is None else model,
        robot,
        oracle_threads=config.sim_threads,
        oracle_physics_steps=config.oracle_physics_steps,
    )
    return MPCController(robot, dynamics, planner, objective, observation_key="measured", device=device)


def fly(config: RunConfig, robot: Robot, model, device: torch.device, video: bool) -> Flight:
    """One flight of the true robot under the config's controller on `model` (None for the oracle)."""
    env = suite.load(
        config.robot,
        config.task,
        task_kwargs={"random": config.seed + FLIGHT_SEED_OFFSET},
        environment_kwargs={"time_limit": config.seconds},
    )
    observer = ObservationModel.for_robot(
        robot, config.obs, config.noise
    )  # the sensors the model was trained on
    controller = make_flight_controller(config, robot, model, device)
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
            controller="mpc",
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
        controller,
        callbacks,
        observer=observer,
        observer_seed=config.seed,
        compute_delay=config.compute_delay,
    )
    dataset = recorder.dataset()
    states, _, _ = dataset.episode(0)
    metrics = flight_metrics(robot, config.task, states, record, env.task.target, config.seconds)
    median_ms = controller.mpc_ms_median if controller.latencies_ms else 0.0
    metrics["mpc_ms_median"] = median_ms
    metrics["realtime_factor"] = realtime_factor(robot.control_dt, median_ms)
    metrics["mpc_fallbacks"] = int(controller.fallbacks)
    metrics["control_latency_steps"] = robot.control_latency
    metrics["compute_delay"] = config.compute_delay
    metrics["late_actions"] = int(record.late_actions)
    return Flight(dataset=dataset, metrics=metrics, frames=list(camera.frames) if video else [])
