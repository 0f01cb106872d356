"""The full stack's configuration: one frozen dataclass, resolved per robot and written with results."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

import mjlearn
from mjlearn.core.settings import check_settings, setting
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.experiments.run_budget import check_run
from mjlearn.robots import Robot, load_robot
from mjlearn.robots.settings import RobotSettings, robot_settings

if TYPE_CHECKING:
    from mjlearn.mpc.planners import PlannerConfig

# What the full stack trains with unless --model-option says otherwise: what flies, not the paper's
# letter. Invariant inputs (no X, Y, Z, yaw; the paper notes X, Y, Z "were not all necessary"): a
# network fed them from data gathered near one point and heading extrapolates as soon as the robot
# drifts, and the Ionocraft's yaw always drifts. 300 epochs: 25 episodes are ~10 Adam steps per epoch,
# and 100 epochs left the MLP undertrained. A linear skip (started at the least-squares fit): over seeds
# 0-9 the MLP MPC's position RMS median went 1.80 -> 1.44 cm on the Crazyflie and 9/10 at 0.43 -> 10/10
# at 0.33 cm on the Ionocraft, the ensemble's 2.69 -> 1.71 cm and 0.36 cm with 7/10 -> 10/10 within
# 0.5 cm (docs/notebook/2026-12-14-tuning-seeds.md, "A linear skip in the networks").
STACK_MODEL_OPTIONS: dict[str, dict[str, object]] = {
    "mlp": {"epochs": 300, "invariant_inputs": True, "linear_skip": True},
    "ensemble": {"invariant_inputs": True, "linear_skip": True},
    "structured": {"invariant_inputs": True},
}

# What flies the true robot: MPC on the model, or a policy trained on the model (mjlearn.policies):
# distilled from that MPC by DAgger, or by gradient through the model (bptt). Built by
# experiments.flight.make_flight_controller.
FlightController = Literal["mpc", "distill", "bptt", "lqr", "pid", "position-pid", "sb3"]
FLIGHT_CONTROLLERS: tuple[str, ...] = get_args(FlightController)
POLICY_CONTROLLERS = ("distill", "bptt")  # the flight controllers that are trained policies
PLANNER_FREE = ("bptt", "lqr", "pid", "position-pid", "sb3")  # the flight controllers that use no planner
LINEAR_MODELS = ("oracle", "lstsq")  # what an LQR can be designed on: MuJoCo's linearisation, the fit


def check_task_options(task: str, robot: Robot, options: dict[str, object]) -> None:
    """Build the task once with `options`, so that an unknown option or a reference that leaves the
    flight box is refused before any work. Raises UnknownNameError for an unknown task, ConfigError."""
    from mjlearn.suite import TASKS

    if task not in TASKS:
        raise UnknownNameError("task", task, TASKS)
    try:
        TASKS[task](robot, **options)
    except TypeError as error:
        raise ConfigError(f"task {task!r} takes no such option {sorted(options)}: {error}") from None


@dataclass(frozen=True)
class RunConfig:
    """Everything `mjlearn run` does; None fields are resolved from the robot (see `resolve`).

    Each field is a setting (mjlearn.core.settings): its flag of `mjlearn run` (and of `study`, and
    those `compare` shares), its TOML key and its bounds are generated from it, in this order.
    """

    robot: str = setting("ionocraft", "robot name or MJCF path (default: %(default)s)")
    task: str = setting(
        "hover",
        "hover, fly-out, track (a reference: --task-option reference=circle) or disturb (default: %(default)s)",
    )  # the task flown
    # a dynamics model or "oracle" (true physics)
    model: str = setting(
        "mlp", "lstsq, mlp, ensemble, structured, gp, physics, residual or oracle (default: %(default)s)"
    )
    # None: the robot's settings (mjlearn.robots.settings): mpc_planner for an MPC flight, else planner
    planner: str | None = setting(
        None,
        "shooting, random, cem, mppi or icem (default: the robot's setting, see `mjlearn robots`: "
        "mpc_planner for the MPC, mppi but for the Ionocraft's random; planner otherwise)",
    )
    controller: FlightController = setting(
        "mpc",
        "what flies: mpc; a policy trained on the model: distill (DAgger from the MPC) or bptt "
        "(gradient through the model); lqr (--model oracle: MuJoCo's linearisation; --model lstsq: the "
        "fit); pid or position-pid (--model oracle); sb3 (--model oracle --sb3-policy FILE: a "
        "stable-baselines3 policy) (default: %(default)s)",
    )
    sb3_policy: str | None = setting(
        None,
        "stable-baselines3 .zip flown by --controller sb3; {seed} in it becomes the run's seed "
        "(scripts/baselines.py writes them) (default: none)",
        metavar="FILE",
    )
    # None fields of the MPC's corrections: the robot's settings (docs/mpc.md says what each rests on)
    offset_free: bool | None = setting(
        None,
        "plan on the model plus the mean of its recent one-step errors (default: on for the LQR "
        "and, as the robot's setting says, the MPC: on but for the Ionocraft)",
    )
    offset_window: int | None = setting(
        None, "control steps that mean averages over (default: the robot's)", metavar="STEPS", low=1
    )
    terminal_cost: bool | None = setting(
        None,
        "hover MPC adds the LQR cost-to-go of its model's linearisation at the horizon's end "
        "(default: the robot's setting: on for the MPC but for the Ionocraft and the realistic variants)",
    )
    lqr_guide: bool | None = setting(
        None,
        "hover MPC scores the plan of an LQR on its model's linearisation among its samples "
        "(default: the robot's setting: on for the MPC but for the Ionocraft and the realistic variants)",
    )
    objective: str | None = setting(None, "MPC cost (default: the task's)")
    # seeds exploration, training, the flights' initial states and the planner
    # (mjlearn.experiments.seeds: the episodes trained on and the flights reported never share a seed)
    seed: int = setting(0, seed=True)
    robot_seed: int | None = setting(
        None,
        "the airframe: a realistic variant's randomised physics, drawn once from this seed and "
        "flown in every episode (default: --seed)",
        seed=True,
    )
    seconds: float | None = setting(None, "flight length (default: the robot's episode)", above=0)
    # None: the robot's setting for this model's MPC (iterations_<model>: crazyflie_real's networks), else 0
    iterations: int | None = setting(
        None,
        "model-based RL rounds: each flies a training flight from a new start and refits on it "
        "(default: the robot's setting: 8 for the MLP and ensemble MPC of crazyflie_real, 0 otherwise)",
        low=0,
    )
    eval_episodes: int = setting(
        3,
        "evaluation flights from held-out starts; the run succeeds when all K do (default: %(default)s)",
        metavar="K",
        low=1,
    )
    explore_controller: str = setting("pid-noise", "pid-noise, pid, random or uniform")
    explore_episodes: int | None = setting(
        None, "default: the robot's explore_transitions / --explore-steps", low=1
    )
    explore_steps: int | None = setting(
        None, "default: the robot's explore_steps (100 unless its file says otherwise)", low=1
    )
    sigma: float | None = setting(None, "exploration noise (N); default: the robot's", low=0)
    obs: str = setting("full", "observation set the model learns on: full, imu or variables")
    noise: float | None = setting(
        None,
        "sensor noise std in exploration and flight, each variable in its units (default: the robot's: "
        "0 for the ideal robots)",
        low=0,
    )
    device: str = setting("cpu", "cpu, cuda or auto")  # torch device for the model and MPC
    # MPC is many tiny ops, and OpenMP threads only contend
    torch_threads: int = setting(1, "torch CPU threads (default: %(default)s)", metavar="N", low=1)
    sim_threads: int | None = setting(
        None, "MuJoCo threads of the oracle's rollouts (default: all cores)", metavar="N", low=1
    )
    oracle_physics_steps: int | None = setting(
        None,
        "oracle integration steps per control step (default: the robot's setting, else exact)",
        metavar="N",
        low=1,
    )
    compute_delay: bool = setting(
        False, "delay each MPC action by the whole control periods its decision took (off by default)"
    )
    realtime: bool = setting(
        False,
        "size the MPC's samples to the control period from a short calibration on this machine "
        "(off by default: a seed flies the same everywhere)",
    )
    camera: str = setting("track")  # video camera
    fps: int = setting(30, low=1)  # video frames per second
    width: int = setting(320, low=1)  # video width in pixels
    height: int = setting(240, low=1)  # video height in pixels
    # (("epochs", 50),): each resolved over STACK_MODEL_OPTIONS and the robot's
    model_options: tuple[tuple[str, object], ...] = setting(
        (), "model config field (repeatable)", flag="model-option", metavar="KEY=VALUE"
    )
    planner_options: tuple[tuple[str, object], ...] = setting(
        (), "planner config field (repeatable)", flag="planner-option", metavar="KEY=VALUE"
    )
    policy_options: tuple[tuple[str, object], ...] = setting(
        (),
        "policy network or training field, for --controller distill or bptt (repeatable)",
        flag="policy-option",
        metavar="KEY=VALUE",
    )
    task_options: tuple[tuple[str, object], ...] = setting(
        (),
        "task field (repeatable): track's reference (circle, figure8, square, step), size (m), period (s); "
        "disturb's wind, gust, push (m/s)",
        flag="task-option",
        metavar="KEY=VALUE",
    )
    video: bool = setting(True, "film the flight: flight.mp4 (default: on)")

    def __post_init__(self) -> None:
        """Every name and value is checked here, before any work: an invalid RunConfig cannot exist.

        Raises UnknownNameError for an unknown robot, task, model, planner, objective, exploration
        controller, observation variable or camera, and ConfigError for a value out of range.
        """
        check_settings(self)
        self._check_names(load_robot(self.robot))
        check_run(self)  # sizes in range; a resolved run's data, fit, planner and policy within memory

    def resolve(self) -> RunConfig:
        """Fill robot-dependent defaults; the result is what runs and what is written."""
        robot = load_robot(self.robot)
        seconds = robot.param("episode_seconds") if self.seconds is None else self.seconds
        settings = robot_settings(robot)  # derived from the compiled model, or read from its <custom>
        steps = self.explore_steps or int(settings["explore_steps"])
        episodes = self.explore_episodes
        if episodes is None:
            episodes = max(1, round(int(settings["explore_transitions"]) / steps))
        sigma = robot.param("exploration_sigma") if self.sigma is None else self.sigma
        options = {
            **self._action_delay(robot),
            **STACK_MODEL_OPTIONS.get(self.model, {}),
            **options_for_model(self.model, robot_model_options(settings)),
            **dict(self.model_options),
        }
        planner_options = {**self._flight_planner_options(settings), **dict(self.planner_options)}
        return dataclasses.replace(
            self,
            planner=self._planner(robot),
            oracle_physics_steps=self.oracle_physics_steps or int(settings["oracle_physics_steps"]),
            model_options=tuple(options.items()),
            planner_options=tuple(planner_options.items()),
            seconds=float(seconds),
            explore_steps=steps,
            explore_episodes=int(episodes),
            sigma=float(sigma),
            objective=self.objective or self.task,
            offset_free=self._offset_free(settings),
            terminal_cost=self._stack_switch("terminal_cost", settings),
            lqr_guide=self._lqr_guide(settings, robot),
            iterations=self._iterations(settings),
            robot_seed=self.seed if self.robot_seed is None else self.robot_seed,
        )

    def _action_delay(self, robot: Robot) -> dict[str, int]:
        """MPC on a robot with control latency plans through the actions on their way: its model learns
        from the actions as they acted (ModelConfig.action_delay = the robot's control_latency)."""
        if self.controller != "mpc" or self.model == "oracle" or not robot.control_latency:
            return {}
        return {"action_delay": robot.control_latency}

    def _flight_planner_options(self, settings: RobotSettings) -> dict[str, object]:
        """The MPC flight's own N, horizon and sigma (mpc_samples, mpc_horizon, mpc_sigma), over the
        planners' (planner_config's planner_*): measured on MPC flights, not on a policy's labelling MPC."""
        if self.controller != "mpc":
            return {}
        return {name: settings[f"mpc_{name}"] for name in ("samples", "horizon", "sigma")}

    def _offset_free(self, settings: RobotSettings) -> bool:
        if self.offset_free is None and self.controller == "lqr":
            return True  # the LQR on a fit holds the fit's bias as an offset without it
        return self._stack_switch("offset_free", settings)

    def _iterations(self, settings: RobotSettings) -> int:
        """As given, else the robot's rounds for this model where they were measured: its MPC flights."""
        if self.iterations is not None:
            return self.iterations
        return settings.iterations(self.model) if self.controller == "mpc" else 0

    def _lqr_guide(self, settings: RobotSettings, robot: Robot) -> bool:
        """As given, else the robot's setting where the planner takes a guide (not shooting's held action)."""
        if self.lqr_guide is not None:
            return self.lqr_guide
        return self._planner(robot) != "shooting" and self._stack_switch("lqr_guide", settings)

    def _stack_switch(self, name: str, settings: RobotSettings) -> bool:
        """An on/off field as given, else the robot's setting, which applies to its MPC flights (not to a
        policy's labelling MPC)."""
        value = getattr(self, name)
        if value is not None:
            return value
        return self.controller == "mpc" and bool(settings[name])

    def planner_settings(self, robot: Robot | None = None, **first: object) -> PlannerConfig:
        """The config of the planner this run plans with (the name as `resolve` gives it), built here
        and nowhere else: the robot's planner defaults, then `first` (make_mpc's seed), then the run's
        planner options. Raises UnknownNameError or ConfigError for a planner or option it cannot take."""
        from mjlearn.mpc.planners import planner_config

        robot = self.robot_spec() if robot is None else robot
        return planner_config(self._planner(robot), robot, **{**first, **dict(self.planner_options)})

    def _planner(self, robot: Robot) -> str:
        """As given, else the robot's mpc_planner for an MPC flight and its planner otherwise."""
        if self.planner:
            return self.planner
        return str(robot_settings(robot)["mpc_planner" if self.controller == "mpc" else "planner"])

    def _check_names(self, robot: Robot) -> None:
        from mjlearn.controllers.registry import EXPLORATION
        from mjlearn.core.device import resolve_device
        from mjlearn.models import MODELS, config_from_dict
        from mjlearn.mpc.dynamics import ORACLE, is_oracle
        from mjlearn.sim.render import camera_id
        from mjlearn.sim.sensors import ObservationModel
        from mjlearn.suite import TASKS
        from mjlearn.suite.objectives import make_objective

        if self.task not in TASKS:
            raise UnknownNameError("task", self.task, TASKS)
        check_task_options(self.task, robot, dict(self.task_options))
        if not is_oracle(self.model):
            if self.model not in MODELS:
                raise UnknownNameError("model", self.model, [*MODELS, ORACLE])
            config_from_dict(MODELS[self.model], dict(self.model_options))
        elif self.model_options:
            raise ConfigError(f"the oracle takes no model options, got {dict(self.model_options)}")
        self.planner_settings(robot)
        if self.lqr_guide and self._planner(robot) == "shooting":
            raise ConfigError(
                "--lqr-guide proposes a sequence of thrusts, and the shooting planner holds one action: "
                "choose --planner random, cem, icem or mppi"
            )
        if self.explore_controller not in EXPLORATION:
            raise UnknownNameError("exploration controller", self.explore_controller, EXPLORATION)
        self._check_controller()
        observer = ObservationModel.for_robot(robot, self.obs)
        make_objective(self.objective or self.task, robot, variables=observer.variables)
        resolve_device(self.device)
        if self.video:
            camera_id(robot.model(), self.camera)

    def _check_controller(self) -> None:
        from mjlearn.mpc.dynamics import is_oracle

        if self.controller not in FLIGHT_CONTROLLERS:
            raise UnknownNameError("flight controller", self.controller, FLIGHT_CONTROLLERS)
        if self.realtime and self.controller != "mpc":
            raise ConfigError(
                f"--realtime sizes the MPC's samples; --controller {self.controller} plans none"
            )
        self._check_classical()
        if self.controller in POLICY_CONTROLLERS:
            from mjlearn.policies import policy_configs

            if is_oracle(self.model):
                raise ConfigError(
                    f"--controller {self.controller} trains a policy on a learned model; the oracle is "
                    f"none (use --controller mpc with the oracle, or a learned --model)"
                )
            policy_configs(self.controller, dict(self.policy_options))
            if dict(self.model_options).get("action_delay", 0):
                raise ConfigError(
                    f"--controller {self.controller} trains a policy whose action acts at once in the "
                    "model; a model with action_delay plans only in MPC (use --controller mpc)"
                )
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

    def _check_classical(self) -> None:
        """The LQR needs a linear model of the full 12-state; the PID flies without a model; rounds of
        model-based RL refit a learned one."""
        if self.iterations and self.model == "oracle":
            raise ConfigError(
                f"--iterations {self.iterations} refits a learned model between flights; the oracle "
                "learns nothing (use --iterations 0, or a learned --model)"
            )
        # other controllers ignore --sb3-policy (compare's base run serves every controller's cells)
        if self.controller == "sb3" and self.sb3_policy is None:
            raise ConfigError("--controller sb3 flies the file --sb3-policy names: give one")
        if self.controller in ("pid", "position-pid", "sb3") and self.model != "oracle":
            raise ConfigError(
                f"--controller {self.controller} flies no model: use --model oracle (no exploration, no fit), "
                f"got {self.model!r}"
            )
        if self.controller != "lqr":
            return
        if self.model not in LINEAR_MODELS:
            raise ConfigError(
                "--controller lqr needs a linear model: --model oracle (MuJoCo's linearisation at hover) "
                f"or --model lstsq (the least-squares fit), got {self.model!r}"
            )
        from mjlearn.robots.state import STATE_NAMES
        from mjlearn.sim.sensors import ObservationModel

        if tuple(ObservationModel(self.obs).variables) != STATE_NAMES:
            raise ConfigError(
                f"--controller lqr needs the full 12-state (--obs full), got --obs {self.obs!r}"
            )

    def robot_spec(self) -> Robot:
        return load_robot(self.robot)

    def fingerprint(self) -> dict:
        """What identifies this run's work (a grid's resume hash): the config and its robot's MJCF digest."""
        return {**self.to_json(), "robot_digest": self.robot_spec().digest}

    def to_json(self) -> dict:
        data = dataclasses.asdict(self)
        data["model_options"] = dict(self.model_options)
        data["planner_options"] = dict(self.planner_options)
        data["policy_options"] = dict(self.policy_options)
        data["task_options"] = dict(self.task_options)
        return data

    def record(self) -> dict:
        """What a run's config.json holds: the mjlearn version and every field."""
        return {"mjlearn_version": mjlearn.__version__, **self.to_json()}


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
    model_options: tuple[tuple[str, object], ...] = ()  # each model gets the keys it has (with base's)

    def __post_init__(self) -> None:
        """Raises ConfigError for no seeds, an empty axis, or a model option no model in the grid has."""
        if not isinstance(self.seeds, int) or isinstance(self.seeds, bool) or self.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {self.seeds!r}")
        for name in ("robots", "models", "planners", "controllers"):
            if not getattr(self, name):
                raise ConfigError(f"a comparison needs at least one of {name}")
        self._check_model_options()
        self._check_controllers()

    @property
    def all_model_options(self) -> tuple[tuple[str, object], ...]:
        """The base run's model options, then the grid's."""
        return (*self.base.model_options, *self.model_options)

    def _check_model_options(self) -> None:
        from mjlearn.models import MODELS
        from mjlearn.mpc.dynamics import ORACLE, is_oracle

        for model in self.models:
            if not is_oracle(model) and model not in MODELS:
                raise UnknownNameError("model", model, [*MODELS, ORACLE])
        fields = {
            m: {f.name for f in dataclasses.fields(MODELS[m].Config)} for m in self.models if m in MODELS
        }
        for key, _ in self.all_model_options:
            if not any(key in names for names in fields.values()):
                known = "; ".join(f"{m}: {', '.join(sorted(names))}" for m, names in fields.items())
                raise ConfigError(
                    f"--model-option {key}: no model in this comparison has it (options of {known or 'none'})"
                )

    def _check_controllers(self) -> None:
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


def robot_model_options(settings: RobotSettings) -> dict[str, object]:
    """The model options a robot's settings ask of every model that has the field: its history, and
    no invariant inputs where its file turns them off (STACK_MODEL_OPTIONS turns them on)."""
    options: dict[str, object] = {"history": settings["history"]} if settings["history"] else {}
    if not settings["invariant_inputs"]:
        options["invariant_inputs"] = False
    return options


def options_for_model(model: str, options: dict[str, object]) -> dict[str, object]:
    """The options that `model`'s config has (a grid's epochs=50 skips lstsq and the oracle)."""
    from mjlearn.models import MODELS

    if model not in MODELS:
        return {}
    fields = {f.name for f in dataclasses.fields(MODELS[model].Config)}
    return {k: v for k, v in options.items() if k in fields}
