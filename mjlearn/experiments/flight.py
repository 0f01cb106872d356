"""One flight of the true robot in the full stack: its controller, sensors, recorder and metrics.

The controller the stack flies is built in one place (`make_flight_controller`), from the config, the
fitted model (None for the oracle) and the exploration data, by a builder registered under the
config's `controller` name, so a new kind of controller is added here and nowhere else. Every
flight times each decision the same way (`TimedController`), whatever decides.
`mpc` plans on the model's dynamics; `distill` and `bptt` are policies trained on the model; `lqr`
is the infinite-horizon LQR on MuJoCo's linearisation (model `oracle`) or on the least-squares fit
(model `lstsq`); `pid` the PID of eqs. (7)-(9) (model `oracle`: it needs none), so every baseline
flies the same initial states through the same stack.

`fly` builds (and for a policy trains) the controller once and flies it from each of the starts it is
given (`mjlearn.experiments.seeds`: a round's training flight, or the run's evaluation flights), each
with its own sensor stream, on the run's one airframe (`robot_seed`). Every controller reads what the
robot's sensors give (the episode loop's `controller_view`); only the oracle's MPC sees the truth.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import torch

from mjlearn import suite
from mjlearn.controllers.lqr import HoverModel, LQRConfig, LQRController
from mjlearn.controllers.pid import PIDController
from mjlearn.controllers.policy import Policy, PolicyController
from mjlearn.controllers.position_pid import PositionPIDController
from mjlearn.controllers.registry import flight_builder, make_controller, register_flight_controller
from mjlearn.controllers.timing import TimedController
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.collect import task_options
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.seeds import EpisodeSeeds
from mjlearn.mpc.build import make_mpc, offset_window
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.realtime import calibrate
from mjlearn.robots import Robot
from mjlearn.sim.linearize import hover_linearization
from mjlearn.sim.loop import Controller, Episode, EpisodeRecord
from mjlearn.sim.recorder import Recorder, simulated_meta
from mjlearn.sim.sensors import ObservationModel
from mjlearn.suite.objectives import make_objective

EXPERT_SEED_STRIDE = 1_000  # a distilled policy's labelling MPCs: planner seed = seed + stride * (slot + 1)


def realtime_factor(control_dt: float, decision_ms: float) -> float | None:
    """Control period / median decision time: >= 1 when decisions keep up with the robot (None when no
    decision time was measured)."""
    return float(control_dt * 1e3 / decision_ms) if decision_ms > 0 else None


@dataclasses.dataclass(frozen=True)
class Flight:
    """One flight of the true robot."""

    dataset: Dataset  # what was flown (states, observations, actions): one episode
    metrics: dict  # flight metrics plus the controller's statistics
    frames: list  # video frames (empty without video)
    policy: Policy | None = None  # the trained policy that flew (saved as policy.pt), None for MPC
    seeds: EpisodeSeeds = (0, 0, 0)  # its (task, controller, sensor) seeds


def labelling_config(config: RunConfig, robot: Robot) -> RunConfig:
    """The run config of the MPC a distilled policy imitates: the flight's, with at least the distill
    trainer's `expert_samples` samples (DistillConfig says why); the flight's own for other controllers."""
    from mjlearn.policies import policy_configs

    if config.controller != "distill":
        return config
    flown = config.planner_settings(robot).samples
    wanted = policy_configs("distill", dict(config.policy_options))[1].expert_samples
    options = {**dict(config.planner_options), "samples": max(flown, wanted)}
    return dataclasses.replace(config, planner_options=tuple(options.items()))


def train_flight_policy(
    config: RunConfig, robot: Robot, model, device: torch.device, data, log=None
) -> Policy:
    """The config's policy (distill or bptt) trained on `model`, starting from the data's states."""
    from mjlearn.policies import train_policy

    flight_planner = config.planner_settings(robot)
    labelling = labelling_config(config, robot)

    def expert(slot: int) -> MPCController:
        seed = config.seed + EXPERT_SEED_STRIDE * (slot + 1)
        return make_mpc(labelling, robot, model, device, observation_key="state", seed=seed)

    return train_policy(
        config.controller,
        robot=robot,
        model=model,
        data=data,
        task=config.task,
        objective=make_objective(
            config.objective, robot, variables=model.variables, target=robot.hover_position
        ),
        expert=expert,
        mpc_horizon=flight_planner.horizon,
        observation=config.obs,
        target=robot.hover_position,
        options=dict(config.policy_options),
        seed=config.seed,
        log=log,
    )


def _lqr_builder(config, robot, model, device, data, log) -> Controller:
    """The LQR on MuJoCo's linearisation at hover (`model` None: the oracle) or on the fitted lstsq model."""
    target = robot.hover_position
    if model is None:
        hover = HoverModel.from_linearization(hover_linearization(robot))
    else:
        hover = HoverModel.from_delta_model(
            *(t.detach().cpu().numpy() for t in (model.A, model.B, model.c)), robot, target
        )
    lqr = LQRConfig(offset_window=offset_window(config, robot))
    return LQRController(robot, hover, target, lqr, observation_key="measured")


def _pid_builder(config, robot, model, device, data, log) -> Controller:
    """The PID hover controller of eqs. (7)-(9), or the cascaded position PID around it
    (`position-pid`; `--model oracle`: they need no model), on the robot's sensors of the 12-state."""
    kind = PositionPIDController if config.controller == "position-pid" else PIDController
    return kind(robot, target=robot.hover_position, observation_key="estimate")


def _mpc_builder(config, robot, model, device, data, log) -> Controller:
    return make_mpc(config, robot, model, device)


def _policy_builder(config, robot, model, device, data, log) -> Controller:
    return PolicyController(train_flight_policy(config, robot, model, device, data, log), "measured")


def _sb3_builder(config, robot, model, device, data, log) -> Controller:
    """A stable-baselines3 policy file (mjlearn.controllers.sb3), `{seed}` in its path the run's seed."""
    return make_controller("sb3", robot, path=str(config.sb3_policy).replace("{seed}", str(config.seed)))


# every RunConfig controller (config.FLIGHT_CONTROLLERS), in the one registry (controllers.registry)
register_flight_controller("mpc", _mpc_builder)
register_flight_controller("distill", _policy_builder)
register_flight_controller("bptt", _policy_builder)
register_flight_controller("lqr", _lqr_builder)
register_flight_controller("pid", _pid_builder)
register_flight_controller("position-pid", _pid_builder)
register_flight_controller("sb3", _sb3_builder)


def make_flight_controller(
    config: RunConfig, robot: Robot, model, device: torch.device, data: Dataset | None = None, log=None
) -> Controller:
    """The controller the stack flies for `config.controller`, on `model` (None: the oracle), reading
    the sensors' "measured" observation; policies are trained here, on the model, from `data`'s states."""
    return flight_builder(config.controller)(config, robot, model, device, data, log)


def flight_env(config: RunConfig, robot: Robot):
    """The task the config's flights fly, on the run's airframe."""
    return suite.load(
        config.robot,
        config.task,
        task_kwargs={**task_options(robot, config.robot_seed), **dict(config.task_options)},
        environment_kwargs={"time_limit": config.seconds},
    )


def fly(
    config: RunConfig,
    robot: Robot,
    model,
    device: torch.device,
    starts: Sequence[EpisodeSeeds],
    video: bool,
    data: Dataset | None = None,
    log=None,
) -> list[Flight]:
    """Flights of the true robot under the config's controller on `model` (None for the oracle), built
    once, one from each of `starts`; the first filmed when `video`. With `config.realtime` the MPC's
    samples are first sized to the control period (mjlearn.mpc.realtime)."""
    env = flight_env(config, robot)
    started = time.perf_counter()
    controller = make_flight_controller(config, robot, model, device, data, log)
    train_s = time.perf_counter() - started
    sizing = size_samples(config, robot, controller, log)
    flights = []
    for index, seeds in enumerate(starts):
        timed = TimedController(controller)
        flying = flight_episode(config, robot, env, timed, seeds, video and index == 0)
        record = flying.episode.run()
        flights.append(flight_result(config, robot, flying, record, controller, timed.latencies_ms, train_s))
        flights[-1].metrics.update(sizing)
    return flights


def size_samples(config: RunConfig, robot: Robot, controller: Controller, log=None) -> dict:
    """The MPC's samples as metrics (`mpc_samples`): in real-time mode sized to the control period by a
    short calibration (`realtime`: what it measured), saying so when even the fewest miss the period."""
    if not isinstance(controller, MPCController):
        return {}
    if not config.realtime:
        return {"mpc_samples": controller.planner.config.samples}
    calibration = calibrate(controller, robot.control_dt)
    if not calibration.meets_period and log is not None:
        log(
            f"--realtime: even N = {calibration.samples} takes {calibration.decision_ms:.2f} ms a decision "
            f"against the {calibration.period_ms:g} ms control period: no N flies in real time here"
        )
    return {"mpc_samples": calibration.samples, "realtime": calibration.to_json()}


@dataclasses.dataclass(frozen=True)
class FlightEpisode:
    """One flight about to fly: its episode and the instruments recording it."""

    episode: Episode
    recorder: Recorder
    camera: object | None  # a VideoRecorder when filmed
    seeds: EpisodeSeeds


def flight_episode(
    config: RunConfig, robot: Robot, env, controller: Controller, seeds: EpisodeSeeds, video: bool
) -> FlightEpisode:
    """The flight from the start and with the sensor stream of `seeds` in `env`, under `controller`."""
    task_seed, _, sensor_seed = seeds
    env.task.seed(task_seed)
    observer = ObservationModel.for_robot(robot, config.obs, config.noise)  # what the model was trained on
    recorder = Recorder(_flight_meta(config, robot, observer))
    callbacks, camera = [recorder], None
    if video:
        from mjlearn.sim.render import VideoConfig, VideoRecorder

        camera = VideoRecorder(VideoConfig(config.camera, config.fps, config.width, config.height))
        callbacks.append(camera)
    episode = Episode(
        env,
        controller,
        callbacks,
        observer=observer,
        observer_seed=sensor_seed,
        compute_delay=config.compute_delay,
        estimator=ObservationModel.for_robot(robot),  # the PID's 12-state beside another observation set
    )
    return FlightEpisode(episode, recorder, camera, tuple(seeds))


def flight_result(
    config: RunConfig,
    robot: Robot,
    flying: FlightEpisode,
    record: EpisodeRecord,
    controller: Controller,
    latencies_ms: Sequence[float],
    train_s: float,
) -> Flight:
    """The flown flight: its data, metrics (with `controller`'s statistics and its decisions' wall
    times `latencies_ms`) and frames."""
    dataset = flying.recorder.dataset()
    states, _, actions = dataset.episode(0)
    task = flying.episode.task
    metrics = flight_metrics(
        robot,
        config.task,
        states,
        record,
        task.target,
        config.seconds,
        actions,
        **task.metric_inputs(len(states)),
    )
    metrics.update(_controller_metrics(config, robot, controller, latencies_ms, train_s))
    metrics["late_actions"] = int(record.late_actions)
    frames = list(flying.camera.frames) if flying.camera is not None else []
    policy = controller.policy if isinstance(controller, PolicyController) else None
    return Flight(dataset=dataset, metrics=metrics, frames=frames, policy=policy, seeds=flying.seeds)


def _flight_meta(config: RunConfig, robot: Robot, observer: ObservationModel) -> DatasetMeta:
    """A flight's metadata: the robot and sensors it flew with, and the controller that flew it."""
    return simulated_meta(
        robot,
        observer,
        config.task,
        config.controller,
        controller_config={
            "planner": config.planner,
            "model": config.model,
            "offset_free": config.offset_free,
        },
        seed=config.seed,
    )


def _controller_metrics(
    config: RunConfig, robot: Robot, controller, latencies_ms: Sequence[float], train_s: float
) -> dict:
    """The flight controller's statistics of one flight: decision times, a policy's training, the MPC's."""
    decision_ms = float(np.median(latencies_ms)) if len(latencies_ms) else 0.0
    metrics = {
        "controller": config.controller,
        "decision_ms_median": decision_ms,
        "realtime_factor": realtime_factor(robot.control_dt, decision_ms),
    }
    policy = controller.policy if isinstance(controller, PolicyController) else None
    metrics["policy_train_s"] = train_s if policy is not None else 0.0
    if policy is not None:
        metrics["policy"] = {k: v for k, v in policy.training.items() if k != "seconds"}
    if isinstance(controller, MPCController):
        metrics["mpc_ms_median"] = controller.mpc_ms_median if controller.latencies_ms else 0.0
        metrics["mpc_fallbacks"] = int(controller.fallbacks)
        metrics["terminal_cost"] = controller.objective.terminal is not None
        metrics["lqr_guide"] = controller.guide is not None
    metrics["control_latency_steps"] = robot.control_latency
    metrics["compute_delay"] = config.compute_delay
    return metrics
