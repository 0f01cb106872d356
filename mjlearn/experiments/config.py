"""The full stack's configuration: one frozen dataclass, resolved per robot and written with results."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mjlearn.errors import ConfigError, UnknownNameError, check_positive
from mjlearn.robots import Robot, load_robot

# Exploration flight budget per robot when not given: Table I for the Ionocraft (25 x 100 steps of
# 1 ms = 2.5 s); 30 s for the Crazyflie (15 x 100 steps of 20 ms).
EXPLORE_SECONDS = {"ionocraft": 2.5, "crazyflie": 30.0}
DEFAULT_EXPLORE_SECONDS = 30.0

# What the full stack trains with unless --model-option says otherwise: what flies, not the paper's
# letter. Invariant inputs (no X, Y, Z, yaw; the paper notes X, Y, Z "were not all necessary"): a
# network fed them from data gathered near one point and heading extrapolates as soon as the robot
# drifts, and the Ionocraft's yaw always drifts. 300 epochs: 25 episodes are ~10 Adam steps per epoch,
# and 100 epochs left the MLP undertrained.
STACK_MODEL_OPTIONS: dict[str, dict[str, object]] = {
    "mlp": {"epochs": 300, "invariant_inputs": True},
    "ensemble": {"invariant_inputs": True},
    "structured": {"invariant_inputs": True},
}


@dataclass(frozen=True)
class RunConfig:
    """Everything `mjlearn run` does; None fields are resolved from the robot (see `resolve`)."""

    robot: str = "ionocraft"  # robot name or MJCF path
    task: str = "hover"  # task flown by the MPC: hover or fly-out
    model: str = "mlp"  # dynamics model (lstsq, mlp, ensemble, structured, gp) or "oracle" (true physics)
    planner: str = "random"  # MPC planner: shooting (Algorithm 1), random, cem, mppi (DEFAULT_PLANNER)
    objective: str | None = None  # MPC cost; default: the task's own (hover or fly-out)
    seed: int = 0  # seeds exploration, training, the flight's initial state and the planner
    seconds: float | None = None  # flight length; default: the robot's episode_seconds
    explore_controller: str = "pid-noise"  # exploration controller: pid-noise, random, uniform
    explore_episodes: int | None = None  # exploration episodes; default: the robot's budget / steps
    explore_steps: int = 100  # control steps per exploration episode (Table I: 100)
    sigma: float | None = None  # exploration noise sigma_u in newtons; default: the robot's
    obs: str = "full"  # observation set the model learns on: full, imu, or comma-separated variables
    iterations: int = 0  # model-based RL rounds after the first flight: add flown data, refit, fly
    video: bool = True  # render flight.mp4
    camera: str = "track"  # video camera
    fps: int = 30  # video frames per second
    width: int = 320  # video width in pixels
    height: int = 240  # video height in pixels
    device: str = "cpu"  # torch device for the model and MPC: cpu, cuda or auto
    torch_threads: int = 1  # torch CPU threads: MPC is many tiny ops, and OpenMP threads only contend
    oracle_threads: int | None = None  # mujoco.rollout threads of the oracle planner (None: all cores)
    model_options: tuple[tuple[str, object], ...] = ()  # model config overrides: (("epochs", 50),)
    planner_options: tuple[tuple[str, object], ...] = ()  # planner config overrides: (("samples", 500),)

    def resolve(self) -> RunConfig:
        """Fill robot-dependent defaults and validate; the result is what runs and what is written."""
        robot = load_robot(self.robot)
        self._check_names(robot)
        if self.explore_steps < 1:
            raise ConfigError(f"explore_steps must be >= 1, got {self.explore_steps}")
        if self.iterations < 0:
            raise ConfigError(f"iterations must be >= 0, got {self.iterations}")
        for name in ("fps", "width", "height", "torch_threads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        seconds = robot.param("episode_seconds") if self.seconds is None else self.seconds
        check_positive("seconds", seconds)
        episodes = self.explore_episodes
        if episodes is None:
            budget = EXPLORE_SECONDS.get(robot.name, DEFAULT_EXPLORE_SECONDS)
            episodes = max(1, round(budget / (self.explore_steps * robot.control_dt)))
        if episodes < 1:
            raise ConfigError(f"explore_episodes must be >= 1, got {episodes}")
        sigma = robot.param("exploration_sigma") if self.sigma is None else self.sigma
        check_positive("sigma", sigma, allow_zero=True)
        options = {**STACK_MODEL_OPTIONS.get(self.model, {}), **dict(self.model_options)}
        return dataclasses.replace(
            self,
            model_options=tuple(options.items()),
            seconds=float(seconds),
            explore_episodes=int(episodes),
            sigma=float(sigma),
            objective=self.objective or self.task,
        )

    def _check_names(self, robot: Robot) -> None:
        """Unknown names and bad settings fail here, before any exploring or fitting."""
        from mjlearn.controllers.exploration import CONTROLLERS
        from mjlearn.device import resolve_device
        from mjlearn.models import MODELS, config_from_dict
        from mjlearn.objectives import OBJECTIVES
        from mjlearn.planners import planner_config
        from mjlearn.sensors import ObservationModel
        from mjlearn.suite import TASKS

        if self.task not in TASKS:
            raise UnknownNameError("task", self.task, TASKS)
        if self.model != "oracle":
            if self.model not in MODELS:
                raise UnknownNameError("model", self.model, [*MODELS, "oracle"])
            config_from_dict(MODELS[self.model], dict(self.model_options))
        planner_config(self.planner, robot, **dict(self.planner_options))
        if self.objective is not None and ":" not in self.objective and self.objective not in OBJECTIVES:
            raise UnknownNameError("objective", self.objective, OBJECTIVES)
        if self.explore_controller not in CONTROLLERS:
            raise UnknownNameError("exploration controller", self.explore_controller, CONTROLLERS)
        ObservationModel(self.obs)
        resolve_device(self.device)

    def robot_spec(self) -> Robot:
        return load_robot(self.robot)

    def to_json(self) -> dict:
        data = dataclasses.asdict(self)
        data["model_options"] = dict(self.model_options)
        data["planner_options"] = dict(self.planner_options)
        return data


@dataclass(frozen=True)
class CompareConfig:
    """A comparison grid; each cell is one `mjlearn run` without video."""

    robots: tuple[str, ...] = ("crazyflie", "ionocraft")  # robots compared
    models: tuple[str, ...] = ("lstsq", "mlp", "ensemble")  # learned models compared (the oracle is added)
    planners: tuple[str, ...] = ("shooting", "cem")  # planners compared
    seeds: int = 5  # seeds 0 .. seeds-1 per combination
    task: str = "hover"  # task flown
    base: RunConfig = RunConfig(video=False)  # everything else, as for mjlearn run
