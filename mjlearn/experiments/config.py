"""The full stack's configuration: one frozen dataclass, resolved per robot and written with results."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mjlearn.errors import ConfigError, UnknownNameError, check_positive, check_seed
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
    planner: str | None = None  # MPC planner: shooting (Algorithm 1), random, cem, mppi; None: the robot's
    controller: str = "mpc"  # what flies: mpc, lqr (model oracle or lstsq) or pid (model oracle)
    offset_free: bool = True  # plan on the model plus its mean one-step error (learned-model MPC, LQR)
    offset_window: int | None = None  # that mean's window in control steps; None: the robot's default
    terminal_cost: bool = True  # hover MPC adds the LQR cost-to-go of its model's linearisation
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
    sim_threads: int | None = None  # MuJoCo threads of the oracle's mujoco.rollout (None: all cores)
    model_options: tuple[tuple[str, object], ...] = ()  # model config overrides: (("epochs", 50),)
    planner_options: tuple[tuple[str, object], ...] = ()  # planner config overrides: (("samples", 500),)

    def __post_init__(self) -> None:
        """Every name and value is checked here, before any work: an invalid RunConfig cannot exist.

        Raises UnknownNameError for an unknown robot, task, model, planner, objective, exploration
        controller, observation variable or camera, and ConfigError for a value out of range.
        """
        check_seed(self.seed)
        for name in ("explore_steps", "iterations", "fps", "width", "height", "torch_threads"):
            value = getattr(self, name)
            lowest = 0 if name == "iterations" else 1
            if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
                raise ConfigError(f"{name} must be a whole number >= {lowest}, got {value!r}")
        for name in ("explore_episodes", "sim_threads", "offset_window"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        if self.seconds is not None:
            check_positive("seconds", self.seconds)
        if self.sigma is not None:
            check_positive("sigma", self.sigma, allow_zero=True)
        self._check_names(load_robot(self.robot))

    def resolve(self) -> RunConfig:
        """Fill robot-dependent defaults; the result is what runs and what is written."""
        from mjlearn.planners import default_planner

        robot = load_robot(self.robot)
        seconds = robot.param("episode_seconds") if self.seconds is None else self.seconds
        episodes = self.explore_episodes
        if episodes is None:
            budget = EXPLORE_SECONDS.get(robot.name, DEFAULT_EXPLORE_SECONDS)
            episodes = max(1, round(budget / (self.explore_steps * robot.control_dt)))
        sigma = robot.param("exploration_sigma") if self.sigma is None else self.sigma
        options = {**STACK_MODEL_OPTIONS.get(self.model, {}), **dict(self.model_options)}
        return dataclasses.replace(
            self,
            model_options=tuple(options.items()),
            seconds=float(seconds),
            explore_episodes=int(episodes),
            sigma=float(sigma),
            objective=self.objective or self.task,
            planner=self.planner or default_planner(robot),
        )

    def _check_names(self, robot: Robot) -> None:
        from mjlearn.controllers.registry import EXPLORATION
        from mjlearn.device import resolve_device
        from mjlearn.dynamics import ORACLE, is_oracle
        from mjlearn.experiments.flight import FLIGHT_CONTROLLERS, check_flight_controller
        from mjlearn.models import MODELS, config_from_dict
        from mjlearn.objectives import make_objective
        from mjlearn.planners import default_planner, planner_config
        from mjlearn.render import camera_id
        from mjlearn.sensors import ObservationModel
        from mjlearn.suite import TASKS

        if self.task not in TASKS:
            raise UnknownNameError("task", self.task, TASKS)
        if not is_oracle(self.model):
            if self.model not in MODELS:
                raise UnknownNameError("model", self.model, [*MODELS, ORACLE])
            config_from_dict(MODELS[self.model], dict(self.model_options))
        elif self.model_options:
            raise ConfigError(f"the oracle takes no model options, got {dict(self.model_options)}")
        planner_config(self.planner or default_planner(robot), robot, **dict(self.planner_options))
        if self.controller not in FLIGHT_CONTROLLERS:
            raise UnknownNameError("controller", self.controller, FLIGHT_CONTROLLERS)
        check_flight_controller(self)
        if self.explore_controller not in EXPLORATION:
            raise UnknownNameError("exploration controller", self.explore_controller, EXPLORATION)
        observer = ObservationModel(self.obs)
        make_objective(self.objective or self.task, robot, variables=observer.variables)
        resolve_device(self.device)
        if self.video:
            camera_id(robot.model(), self.camera)

    @property
    def flyer(self) -> str:
        """What flies, in words: the planner's MPC ("random MPC") or the controller ("LQR")."""
        return f"{self.planner} MPC" if self.controller == "mpc" else self.controller.upper()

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
    base: RunConfig = dataclasses.field(default_factory=lambda: RunConfig(video=False))  # as for mjlearn run

    def __post_init__(self) -> None:
        if not isinstance(self.seeds, int) or isinstance(self.seeds, bool) or self.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {self.seeds!r}")
        for name in ("robots", "models", "planners"):
            if not getattr(self, name):
                raise ConfigError(f"a comparison needs at least one of {name}")
