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

if TYPE_CHECKING:
    from mjlearn.mpc.planners import PlannerConfig

# Exploration flight budget per robot when not given: Table I for the Ionocraft (25 x 100 steps of
# 1 ms = 2.5 s); 30 s for the Crazyflie (15 x 100 steps of 20 ms); the realistic variants get the same
# budgets as their ideal robots.
# ionocraft_real: four times the ideal's 2.5 s. Its 10 ms control step gives a tenth of the transitions
# per second of the ideal's 1 ms (2.5 s: 250); with 10 s the MLP MPC holds seeds 0-9 within 1.3 cm,
# with 2.5 s no learned model holds any, and with 5 s least squares tips over in 2 of 10 (docs/notebook/2026-12-14-tuning-seeds.md)
EXPLORE_SECONDS = {"ionocraft": 2.5, "crazyflie": 30.0, "ionocraft_real": 10.0, "crazyflie_real": 30.0}
DEFAULT_EXPLORE_SECONDS = 30.0
DEFAULT_EXPLORE_STEPS = 100  # control steps per exploration episode (Table I)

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
FlightController = Literal["mpc", "distill", "bptt", "lqr", "pid", "position-pid"]
FLIGHT_CONTROLLERS: tuple[str, ...] = get_args(FlightController)
POLICY_CONTROLLERS = ("distill", "bptt")  # the flight controllers that are trained policies
PLANNER_FREE = ("bptt", "lqr", "pid", "position-pid")  # the flight controllers that use no planner
LINEAR_MODELS = ("oracle", "lstsq")  # what an LQR can be designed on: MuJoCo's linearisation, the fit


# What the full stack flies a robot with unless flags say otherwise, per robot (a robot without an
# entry flies the defaults above). "iterations" are model-based RL rounds per model (MPC flights only),
# "planner" replaces DEFAULT_PLANNER, "planner_options" the planners' own
# per-robot defaults ("mpc_planner" and "mpc_planner_options" only in MPC flights, not a policy's
# labelling MPC: like "offset_free" and "terminal_cost", measured on those flights), "model_options"
# apply to every model that has the field (after STACK_MODEL_OPTIONS), "oracle_physics_steps" is the
# oracle's integration steps per control step, "explore_steps" control steps per exploration episode.
# Measured (docs/notebook/2026-12-14-tuning-seeds.md, realistic robots):
# - history 3 (Lambert et al. 2019 needed 3 past states and actions for a real Crazyflie): with the
#   variants' latency and motor lag a decided action acts steps later, which a model without history
#   cannot see (crazyflie_real, MLP, 10-step attitude / rate error 0.57 / 0.46 without, 0.063 / 0.041 with).
# - ionocraft_real explores in 25 episodes of 10 steps (0.1 s each, as the ideal's 25 x 100 steps of
#   1 ms): the PID does not hold x-y, and 100-step episodes of 10 ms drift out of the flight box.
# - MPPI, not `random`: random samples around the nominal hover thrust, and a robot whose motors differ
#   by a few percent needs a steady offset from it, which random samples reach too rarely (oracle,
#   crazyflie_real seed 0, 2 s: position RMS 39.9 cm with random, 4.6 cm with MPPI); crazyflie_real
#   keeps the ideal's 2 mN planner sigma (its exploration sigma is half the ideal's).
# - ionocraft_real: 10 steps (100 ms) and sigma 2.5 uN (a tenth of Table I's: one control step of
#   10 ms turns a 2.5 uN thrust difference into 0.2 rad/s of body rate), N = 50 as Table I; 15 steps
#   let least squares (25 s of data, offset-free) stray or tip in 3 of 10 seeds, 10 steps none (0.32-0.65
#   cm), 25 steps all; the oracle too is tighter at 10 (1.14 -> 0.2-0.4 cm). Offset-free: the thrusters'
#   gain spread is a steady torque (10 s, 10 steps, seeds 0-9: lstsq 10/10 with it, 2/10 without; MLP
#   10/10 and 4/10).
#   Its oracle integrates 1 ms steps (10 per control step, not 100: position error 0.13 mm over 150 ms
#   against the exact oracle, and 10x cheaper).
STACK_ROBOT_DEFAULTS: dict[str, dict[str, object]] = {
    # offset-free MPC: position RMS median 5.2 -> 3.4 cm over seeds 0-9, 10/10 both; then N = 1000 and
    # sigma 1 mN (affordable once offset-free MPC took the fused path: ~6 ms of the 20 ms period):
    # 3.4 -> 1.8 cm, 10/10, 7/10 within 2 cm (N = 2000: 1.6 cm at twice the time; docs/results.md)
    # then the terminal cost (the LQR cost-to-go of the model's own linearisation), with the linear skip:
    # 1.44 -> 1.22 cm, 10/10, 7/10 -> 8/10 within 2 cm; then MPPI over 7 steps (the terminal cost
    # values what lies beyond; the MLP's errors compound over longer horizons): 1.22 -> 0.95 cm,
    # 10/10 within 2 cm; then the LQR guide (its plan on the model's own linearisation scored among the
    # samples: a faster approach from the random start): MLP 0.94 -> 0.85 cm, worst seed 1.90 -> 1.54,
    # lstsq and the ensemble alike (docs/notebook/2026-12-14-tuning-seeds.md)
    "crazyflie": {
        "offset_free": True,
        "terminal_cost": True,
        "lqr_guide": True,
        "mpc_planner": "mppi",
        "mpc_planner_options": {"samples": 1000, "sigma": 0.001, "horizon": 7},
    },
    # crazyflie_real: offset-free (its motors' gain spread is a steady torque: lstsq 0/10 -> 5/10) and
    # no invariant inputs (its yaw drifts 0.5-0.9 rad while exploring, and a network without yaw cannot
    # turn body velocities into x-y changes: MLP 0/5 -> 1/5, ensemble 0/5 -> 2/5, seeds 0-4); 10 steps
    # and, for the networks, 8 rounds of model-based RL: no planner setting, network size or input set
    # lifts the MLP MPC above 3/10 seeds within 5 cm on the exploration data alone, its own flights do
    # (rounds 0, 1, 3, 5, 8 at 10 steps: 3, 4, 7, 8, 10 of 10 within 5 cm; the ensemble 9/10 with 8,
    # 1/10 at the defaults before); least squares does better without them (10 steps: 7/10 flights
    # held, 4 within 5 cm; with 8 rounds 3/10, 2 within 5 cm; docs/results.md)
    "crazyflie_real": {
        "planner": "mppi",
        "planner_options": {"sigma": 0.002, "horizon": 10},
        "iterations": {"mlp": 8, "ensemble": 8},
        "model_options": {"history": 3, "invariant_inputs": False},
        "offset_free": True,
    },
    "ionocraft_real": {
        "model_options": {"history": 3},
        "explore_steps": 10,
        "planner": "mppi",
        "planner_options": {"samples": 50, "horizon": 10, "sigma": 2.5e-6},
        "oracle_physics_steps": 10,
        "offset_free": True,
    },
}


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


def stack_defaults(robot: Robot) -> dict[str, object]:
    """The full stack's defaults for this robot (empty for robots without any)."""
    return STACK_ROBOT_DEFAULTS.get(robot.name, {})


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
    # None: the robot's stack default (STACK_ROBOT_DEFAULTS), else DEFAULT_PLANNER
    planner: str | None = setting(
        None,
        "shooting, random, cem, mppi or icem (default: the robot's stack default: mppi for the MPC of "
        "crazyflie and the realistic variants, random otherwise)",
    )
    controller: FlightController = setting(
        "mpc",
        "what flies: mpc; a policy trained on the model: distill (DAgger from the MPC) or bptt "
        "(gradient through the model); lqr (--model oracle: MuJoCo's linearisation; --model lstsq: the "
        "fit); pid or position-pid (--model oracle) (default: %(default)s)",
    )
    # None fields of the MPC's corrections: the robot's stack default (docs/mpc.md says what each rests on)
    offset_free: bool | None = setting(
        None,
        "plan on the model plus the mean of its recent one-step errors (default: on for the LQR "
        "and the MPC of crazyflie, crazyflie_real and ionocraft_real, off for other MPC)",
    )
    offset_window: int | None = setting(
        None, "control steps that mean averages over (default: the robot's)", metavar="STEPS", low=1
    )
    terminal_cost: bool | None = setting(
        None,
        "hover MPC adds the LQR cost-to-go of its model's linearisation at the horizon's end "
        "(default: on for the MPC of crazyflie, off otherwise)",
    )
    lqr_guide: bool | None = setting(
        None,
        "hover MPC scores the plan of an LQR on its model's linearisation among its samples "
        "(default: on for the MPC of crazyflie, off otherwise)",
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
    # None: the robot's stack default for this model's MPC (crazyflie_real's networks), else 0
    iterations: int | None = setting(
        None,
        "model-based RL rounds: each flies a training flight from a new start and refits on it "
        "(default: the robot's stack default: 8 for the MLP and ensemble MPC of crazyflie_real, 0 otherwise)",
        low=0,
    )
    eval_episodes: int = setting(
        3,
        "evaluation flights from held-out starts; the run succeeds when all K do (default: %(default)s)",
        metavar="K",
        low=1,
    )
    explore_controller: str = setting("pid-noise", "pid-noise, pid, random or uniform")
    explore_episodes: int | None = setting(None, "default: the robot's exploration budget", low=1)
    explore_steps: int | None = setting(None, "default: the robot's stack default, else 100", low=1)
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
        "oracle integration steps per control step (default: the robot's stack default, else exact)",
        metavar="N",
        low=1,
    )
    compute_delay: bool = setting(
        False, "delay each MPC action by the whole control periods its decision took (off by default)"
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
        "disturb's wind (m/s)",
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
        defaults = stack_defaults(robot)
        steps = self.explore_steps or int(defaults.get("explore_steps", DEFAULT_EXPLORE_STEPS))
        episodes = self.explore_episodes
        if episodes is None:
            budget = EXPLORE_SECONDS.get(robot.name, DEFAULT_EXPLORE_SECONDS)
            episodes = max(1, round(budget / (steps * robot.control_dt)))
        sigma = robot.param("exploration_sigma") if self.sigma is None else self.sigma
        options = {
            **self._action_delay(robot),
            **STACK_MODEL_OPTIONS.get(self.model, {}),
            **options_for_model(self.model, dict(defaults.get("model_options", {}))),
            **dict(self.model_options),
        }
        planner_options = {
            **dict(defaults.get("planner_options", {})),
            **(dict(defaults.get("mpc_planner_options", {})) if self.controller == "mpc" else {}),
            **dict(self.planner_options),
        }
        return dataclasses.replace(
            self,
            planner=self._planner(robot),
            oracle_physics_steps=self.oracle_physics_steps or defaults.get("oracle_physics_steps"),
            model_options=tuple(options.items()),
            planner_options=tuple(planner_options.items()),
            seconds=float(seconds),
            explore_steps=steps,
            explore_episodes=int(episodes),
            sigma=float(sigma),
            objective=self.objective or self.task,
            offset_free=self._offset_free(defaults),
            terminal_cost=self._stack_switch("terminal_cost", defaults),
            lqr_guide=self._lqr_guide(defaults, robot),
            iterations=self._iterations(defaults),
            robot_seed=self.seed if self.robot_seed is None else self.robot_seed,
        )

    def _action_delay(self, robot: Robot) -> dict[str, int]:
        """MPC on a robot with control latency plans through the actions on their way: its model learns
        from the actions as they acted (ModelConfig.action_delay = the robot's control_latency)."""
        if self.controller != "mpc" or self.model == "oracle" or not robot.control_latency:
            return {}
        return {"action_delay": robot.control_latency}

    def _offset_free(self, defaults: dict[str, object]) -> bool:
        if self.offset_free is None and self.controller == "lqr":
            return True  # the LQR on a fit holds the fit's bias as an offset without it
        return self._stack_switch("offset_free", defaults)

    def _iterations(self, defaults: dict[str, object]) -> int:
        """As given, else the stack default for this model where it was measured: its MPC flights."""
        if self.iterations is not None:
            return self.iterations
        if self.controller != "mpc":
            return 0
        return int(dict(defaults.get("iterations", {})).get(self.model, 0))

    def _lqr_guide(self, defaults: dict[str, object], robot: Robot) -> bool:
        """As given, else the stack default where the planner takes a guide (not shooting's held action)."""
        if self.lqr_guide is not None:
            return self.lqr_guide
        return self._planner(robot) != "shooting" and self._stack_switch("lqr_guide", defaults)

    def _stack_switch(self, name: str, defaults: dict[str, object]) -> bool:
        """An on/off field as given, else the robot's stack default, which was measured on its MPC
        flights (not on a policy's labelling MPC)."""
        value = getattr(self, name)
        if value is not None:
            return value
        return self.controller == "mpc" and bool(defaults.get(name))

    def planner_settings(self, robot: Robot | None = None, **first: object) -> PlannerConfig:
        """The config of the planner this run plans with (the name as `resolve` gives it), built here
        and nowhere else: the robot's planner defaults, then `first` (make_mpc's seed), then the run's
        planner options. Raises UnknownNameError or ConfigError for a planner or option it cannot take."""
        from mjlearn.mpc.planners import planner_config

        robot = self.robot_spec() if robot is None else robot
        return planner_config(self._planner(robot), robot, **{**first, **dict(self.planner_options)})

    def _planner(self, robot: Robot) -> str:
        from mjlearn.mpc.planners import DEFAULT_PLANNER

        if self.planner:
            return self.planner
        defaults = stack_defaults(robot)
        if self.controller == "mpc" and "mpc_planner" in defaults:
            return str(defaults["mpc_planner"])
        return str(defaults.get("planner", DEFAULT_PLANNER))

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
        if self.controller in ("pid", "position-pid") and self.model != "oracle":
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


def options_for_model(model: str, options: dict[str, object]) -> dict[str, object]:
    """The options that `model`'s config has (a grid's epochs=50 skips lstsq and the oracle)."""
    from mjlearn.models import MODELS

    if model not in MODELS:
        return {}
    fields = {f.name for f in dataclasses.fields(MODELS[model].Config)}
    return {k: v for k, v in options.items() if k in fields}
