"""The full stack's configuration: one frozen dataclass, resolved per robot and written with results."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, get_args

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

# What flies the true robot: MPC on the model, or a policy trained on the model (mjlearn.policies):
# distilled from that MPC by DAgger, or by gradient through the model (bptt). Built by
# experiments.flight.make_flight_controller.
FlightController = Literal["mpc", "distill", "bptt"]
FLIGHT_CONTROLLERS: tuple[str, ...] = get_args(FlightController)
POLICY_CONTROLLERS = ("distill", "bptt")  # the flight controllers that are trained policies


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
    sim_threads: int | None = None  # MuJoCo threads of the oracle's mujoco.rollout (None: all cores)
    model_options: tuple[tuple[str, object], ...] = ()  # model config overrides: (("epochs", 50),)
    planner_options: tuple[tuple[str, object], ...] = ()  # planner config overrides: (("samples", 500),)
    controller: FlightController = "mpc"  # what flies the robot: mpc, distill or bptt (a policy on the model)
    policy_options: tuple[tuple[str, object], ...] = ()  # policy network/training overrides: (("rounds", 6),)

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
        for name in ("explore_episodes", "sim_threads"):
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
        )

    def _check_names(self, robot: Robot) -> None:
        from mjlearn.controllers.registry import EXPLORATION
        from mjlearn.device import resolve_device
        from mjlearn.dynamics import ORACLE, is_oracle
        from mjlearn.models import MODELS, config_from_dict
        from mjlearn.objectives import make_objective
        from mjlearn.planners import planner_config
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
        planner_config(self.planner, robot, **dict(self.planner_options))
        if self.explore_controller not in EXPLORATION:
            raise UnknownNameError("exploration controller", self.explore_controller, EXPLORATION)
        self._check_controller()
        observer = ObservationModel(self.obs)
        make_objective(self.objective or self.task, robot, variables=observer.variables)
        resolve_device(self.device)
        if self.video:
            camera_id(robot.model(), self.camera)

    def _check_controller(self) -> None:
        from mjlearn.dynamics import is_oracle

        if self.controller not in FLIGHT_CONTROLLERS:
            raise UnknownNameError("flight controller", self.controller, FLIGHT_CONTROLLERS)
        if self.controller in POLICY_CONTROLLERS:
            from mjlearn.policies import policy_configs

            if is_oracle(self.model):
                raise ConfigError(
                    f"--controller {self.controller} trains a policy on a learned model; the oracle is "
                    f"none (use --controller mpc with the oracle, or a learned --model)"
                )
            policy_configs(self.controller, dict(self.policy_options))
            if self.controller == "distill" and dict(self.model_options).get("history", 0):
                raise ConfigError(
                    "--controller distill needs a model without history (the labelling MPC's window "
                    "would hold its own actions, not the policy's); use --controller bptt"
                )
        elif self.policy_options:
            raise ConfigError(
                f"policy options {dict(self.policy_options)} apply to --controller distill or bptt, "
                f"not {self.controller}"
            )

    def robot_spec(self) -> Robot:
        return load_robot(self.robot)

    def to_json(self) -> dict:
        data = dataclasses.asdict(self)
        data["model_options"] = dict(self.model_options)
        data["planner_options"] = dict(self.planner_options)
        data["policy_options"] = dict(self.policy_options)
        return data


@dataclass(frozen=True)
class CompareConfig:
    """A comparison grid; each cell is one `mjlearn run` without video."""

    robots: tuple[str, ...] = ("crazyflie", "ionocraft")  # robots compared
    models: tuple[str, ...] = ("lstsq", "mlp", "ensemble")  # learned models compared (the oracle is added)
    planners: tuple[str, ...] = ("shooting", "cem")  # planners compared
    controllers: tuple[str, ...] = (
        "mpc",
    )  # flight controllers compared (mpc, distill, bptt); the oracle flies mpc
    seeds: int = 5  # seeds 0 .. seeds-1 per combination
    task: str = "hover"  # task flown
    policy_options: tuple[
        tuple[str, object], ...
    ] = ()  # for distill/bptt cells, each taking the fields it has
    base: RunConfig = dataclasses.field(default_factory=lambda: RunConfig(video=False))  # as for mjlearn run

    def __post_init__(self) -> None:
        if not isinstance(self.seeds, int) or isinstance(self.seeds, bool) or self.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {self.seeds!r}")
        for name in ("robots", "models", "planners", "controllers"):
            if not getattr(self, name):
                raise ConfigError(f"a comparison needs at least one of {name}")
        for controller in self.controllers:
            if controller not in FLIGHT_CONTROLLERS:
                raise UnknownNameError("flight controller", controller, FLIGHT_CONTROLLERS)
        if self.policy_options:
            from mjlearn.policies import TRAINERS, policy_fields

            fields = {name for c in self.controllers if c in TRAINERS for name in policy_fields(c)}
            unknown = sorted({k for k, _ in self.policy_options} - fields)
            if unknown:
                raise ConfigError(
                    f"policy options {unknown} belong to none of the compared policies "
                    f"({', '.join(c for c in self.controllers if c in TRAINERS) or 'none'})"
                )
