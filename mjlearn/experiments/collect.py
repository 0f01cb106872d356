"""Collecting exploration data: fly many seeded episodes and record them as one `Dataset`.

Episode i draws its seeds (task initial state, controller noise, sensor noise) from
`SeedSequence(config.seed, spawn_key=(i,))`, so the same config gives a bit-identical dataset and
episode i does not depend on how many episodes are asked for (`mjlearn run` draws its other flights
from other spawn keys: `mjlearn.experiments.seeds`). With `robot_seed` a randomising robot is one
airframe, drawn once from that seed and flown in every episode (`airframe`); without it each episode
draws its own (domain randomisation). A closed-loop explorer (the PID of `pid-noise`) flies on what
the robot's sensors give: the observation set's reading when it is the 12-state, else the robot's own
full-state sensors beside it (the loop's `estimate`). Ctrl-C stops collection cleanly: the episodes
finished so far are returned (the CLI then writes them).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import sys
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from mjlearn import suite
from mjlearn.controllers.registry import EXPLORATION, OPEN_LOOP, make_controller
from mjlearn.core.budgets import (
    AddressReserve,
    allocation_failure,
    check_disk,
    check_memory,
    check_sizes,
    data_need,
)
from mjlearn.core.fileio import dumps
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.experiments.config import check_task_options
from mjlearn.robots import Robot, load_robot
from mjlearn.robots.variation import PhysicsDraw, draw_physics
from mjlearn.sim.loop import run_episode
from mjlearn.sim.open_loop_episodes import OpenLoopRunner
from mjlearn.sim.recorder import Recorder, simulated_meta
from mjlearn.sim.sensors import ObservationModel


@dataclass(frozen=True)
class CollectConfig:
    """What to collect. Defaults reproduce Table I for the Ionocraft (250 x 100 steps, sigma_u 25 uN)."""

    robot: str = "ionocraft"  # robot name (models_xml/) or path to an MJCF file
    controller: str = "random"  # exploration controller: random, pid-noise, uniform (or pid)
    episodes: int = 250  # sequences to fly (Table I: 250 training samples)
    steps: int = 100  # control steps per sequence (Table I: sequence length 100)
    sigma: float | None = None  # N, std of the thrust noise; None: the robot's exploration_sigma
    obs: str = "full"  # observation set: full, imu, or comma-separated variables
    noise: float | tuple[float, ...] | None = None  # sensor noise std, one or one per variable; None: the
    # robot's (zero for an ideal robot; a realistic one's IMU and motion-capture noise)
    rate_hz: float | None = None  # sensor rate (zero-order hold); None: the robot's imu_rate for sets that
    # read the IMU, else every control step
    seed: int = 0  # base seed; episode i uses SeedSequence(seed, spawn_key=(i,))
    robot_seed: int | None = None  # a randomising robot's airframe, flown in every episode; None: each
    # episode draws its own physics
    task: str = "hover"  # task whose initial states and termination the episodes use
    # the task's options (track's reference, size, period; disturb's wind, disturbance): KEY, VALUE pairs
    task_options: tuple[tuple[str, object], ...] = ()
    fast: bool = False  # step open-loop controllers (random, uniform) in batches through mujoco.rollout
    sim_threads: int | None = None  # MuJoCo threads of the batched path; None: all cores

    def __post_init__(self) -> None:
        for name in ("episodes", "steps"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        if self.sigma is not None and not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ConfigError(f"sigma must be a finite number of newtons >= 0, got {self.sigma!r}")
        if self.noise is not None and (
            not np.all(np.isfinite(self.noise)) or np.any(np.asarray(self.noise) < 0)
        ):
            raise ConfigError(f"sensor noise std must be finite and >= 0, got {self.noise!r}")
        if self.rate_hz is not None and not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"measurement rate must be a number of Hz > 0, got {self.rate_hz!r}")
        for name in ("seed", "robot_seed"):
            value = getattr(self, name)
            if name == "robot_seed" and value is None:
                continue
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
                raise ConfigError(f"{name} must be a whole number >= 0, got {value!r}")
        if self.controller not in EXPLORATION:
            raise UnknownNameError("exploration controller", self.controller, EXPLORATION)
        if self.task not in suite.TASKS:
            raise UnknownNameError("task", self.task, suite.TASKS)
        if self.fast and self.controller not in OPEN_LOOP:
            raise ConfigError(
                f"the fast path runs open-loop controllers ({', '.join(OPEN_LOOP)}), not {self.controller!r}"
            )
        if self.fast and self.task not in FAST_TASKS:
            raise ConfigError(
                f"the fast path flies {' and '.join(FAST_TASKS)} only: task {self.task!r} acts (a reference "
                "observed, disturbances applied) at every control step of the episode loop; leave out --fast"
            )
        check_task_options(self.task, load_robot(self.robot), dict(self.task_options))
        if self.sim_threads is not None and self.sim_threads < 1:
            raise ConfigError(f"sim_threads must be >= 1 (or None for all cores), got {self.sim_threads!r}")
        check_collection(self)  # counts in range, the episodes' memory within this machine's


def check_collection(config: CollectConfig, out: str | os.PathLike[str] | None = None) -> None:
    """A collection's counts in range (mjlearn.core.budgets), the memory of the episodes it records (the
    recorder's and the dataset's copies) within what the machine has available, and with `out` the
    dataset file within its disk's free space. Raises ConfigError."""
    check_sizes(config)
    d = len(ObservationModel(config.obs).variables)
    field, value = "episodes x steps", f"{config.episodes} x {config.steps}"
    check_memory([data_need(field, value, config.episodes, config.steps, d, "the episodes it records", 2)])
    if out is not None:
        check_disk(data_need(field, value, config.episodes, config.steps, d, "the dataset file", 1), out)


FAST_TASKS = ("hover", "fly-out")  # tasks whose episodes are their initial state and termination alone
STOPPED_BY_INTERRUPT = "interrupted"  # Ctrl-C (SIGINT)
STOPPED_BY_MEMORY = "out of memory"  # an allocation failed: the episodes finished before it are kept


@dataclass(frozen=True)
class CollectSummary:
    """What a collection produced."""

    episodes: int  # episodes finished (and in the dataset)
    transitions: int  # control steps recorded
    seconds: float  # simulated flight time
    early_ends: dict[str, int]  # episodes that ended before `steps`, counted per end reason
    requested: int  # episodes asked for
    stopped_by: str | None = None  # what stopped it before all were flown: STOPPED_BY_*; None: nothing
    dropped: int = 0  # episodes flown, then dropped: the memory left could not hold them in the dataset

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C stopped the collection before all episodes were flown."""
        return self.stopped_by == STOPPED_BY_INTERRUPT

    def lines(self) -> list[str]:
        """A human-readable summary."""
        early = sum(self.early_ends.values())
        why = ", ".join(f"{reason} {count}" for reason, count in sorted(self.early_ends.items()))
        stopped = "" if self.stopped_by is None else f" ({self.stopped_by})"
        stopped += f" ({self.dropped} more flown, dropped for want of memory)" if self.dropped else ""
        return [
            f"episodes: {self.episodes} of {self.requested}{stopped}",
            f"transitions: {self.transitions}",
            f"flight seconds: {self.seconds:.6g}",
            f"episodes ended early: {early}" + (f" ({why})" if why else ""),
        ]


def stream_seeds(seed: int, key: tuple[int, ...]) -> tuple[int, int, int]:
    """(task, controller, sensor) seeds of the episode with SeedSequence spawn key `key` under `seed`."""
    task, controller, sensor = np.random.SeedSequence(seed, spawn_key=key).generate_state(3)
    return int(task), int(controller), int(sensor)


def episode_seeds(seed: int, episode: int) -> tuple[int, int, int]:
    """(task, controller, sensor) seeds of exploration episode `episode`."""
    return stream_seeds(seed, (episode,))


def airframe(robot: Robot, robot_seed: int) -> PhysicsDraw:
    """The robot with seed `robot_seed`: one draw of a randomising robot's physics ranges (mass,
    inertia, each motor's gain and time constant), the same in every episode it flies."""
    return draw_physics(robot, np.random.RandomState(robot_seed))


def task_options(robot: Robot, robot_seed: int | None) -> dict:
    """The task's keyword arguments for one airframe (`robot_seed`), or none for per-episode draws."""
    return {} if robot_seed is None else {"physics": airframe(robot, robot_seed)}


def collect(config: CollectConfig, progress: bool = False) -> tuple[Dataset, CollectSummary]:
    """Fly `config.episodes` episodes and return them as a Dataset, with a summary.

    `progress` shows a tqdm bar on stderr. Ctrl-C, or memory running out, returns the episodes
    finished so far: the summary says what stopped it, the dataset's metadata is `interrupted` and its
    `collect_report` gives the episodes asked for and gathered.
    """
    robot = load_robot(config.robot)
    kwargs = {**task_options(robot, config.robot_seed), **dict(config.task_options)}
    env = suite.load(config.robot, config.task, task_kwargs=kwargs)
    observer = ObservationModel.for_robot(robot, config.obs, config.noise, config.rate_hz)
    sigma = getattr(make_controller(config.controller, robot, sigma=config.sigma), "sigma", 0.0)
    recorder = Recorder(  # with a reserve: memory running out still leaves room to write what was flown
        simulated_meta(
            robot,
            observer,
            config.task,
            config.controller,
            controller_config={"sigma": sigma},
            seed=config.seed,
            collect_config=json.loads(dumps(dataclasses.asdict(config))),  # plain JSON types
        ),
        reserve=AddressReserve(),
    )
    stopped_by = _fly(config, env, observer, recorder, progress)
    dataset, stopped_by, dropped = _recorded(recorder, stopped_by, config.episodes)
    records = recorder.records
    early = collections.Counter(r.end_reason for r in records if r.steps < config.steps)
    summary = CollectSummary(
        episodes=len(records),
        transitions=sum(r.steps for r in records),
        seconds=sum(r.steps for r in records) * robot.control_dt,
        early_ends=dict(early),
        requested=config.episodes,
        stopped_by=stopped_by,
        dropped=dropped,
    )
    return dataset, summary


def _fly(config: CollectConfig, env, observer: ObservationModel, recorder: Recorder, progress: bool):
    """Fly the episodes into `recorder`; what stopped it early (a STOPPED_BY_*), None where nothing did."""
    with tqdm(total=config.episodes, disable=not progress, file=sys.stderr, unit="episode") as bar:
        try:
            if config.fast:
                _fly_fast(config, env, observer, recorder, bar)
            else:
                _fly_loop(config, env, observer, recorder, bar)
        except KeyboardInterrupt:
            return STOPPED_BY_INTERRUPT
        except Exception as error:  # numpy's, MuJoCo's or Python's allocations
            if allocation_failure(error) is None:
                raise
            return STOPPED_BY_MEMORY
        finally:
            recorder.discard_episode()  # an episode cut short is not kept (and its rows are freed)
    return None


def _recorded(recorder: Recorder, stopped_by: str | None, requested: int) -> tuple[Dataset, str | None, int]:
    """(the recorded episodes as a dataset, what stopped the collection, episodes dropped): where the
    memory left cannot hold the dataset beside the episodes, the newest half is dropped until it can
    (a dropped episode frees what its copy in the dataset needs). The dataset's metadata says whether
    the collection was cut short (`interrupted`) and what it asked for and holds (`collect_report`)."""
    gathered = len(recorder.records)
    while True:
        kept = len(recorder.records)
        report = {
            "episodes_requested": requested,
            "episodes_gathered": kept,
            "episodes_dropped": gathered - kept,  # flown, then dropped for want of memory
            "stopped_by": stopped_by,
        }
        try:
            return (
                recorder.dataset(interrupted=stopped_by is not None, collect_report=report),
                stopped_by,
                gathered - kept,
            )
        except MemoryError:
            if kept <= 1:
                raise
            stopped_by = STOPPED_BY_MEMORY
            recorder.keep(kept // 2)


def _fly_loop(config: CollectConfig, env, observer: ObservationModel, recorder: Recorder, bar) -> None:
    seconds = config.steps * env.control_timestep()
    # a closed-loop explorer flies on the robot's own sensors of the 12-state (unused where the
    # observation set is the 12-state: the loop's estimate is then that reading)
    estimator = None if config.controller in OPEN_LOOP else ObservationModel.for_robot(env.task.robot)
    for i in range(config.episodes):
        task_seed, controller_seed, sensor_seed = episode_seeds(config.seed, i)
        env.task.seed(task_seed)
        controller = make_controller(
            config.controller, env.task.robot, sigma=config.sigma, seed=controller_seed
        )
        run_episode(
            env,
            controller,
            [recorder],
            seconds=seconds,
            observer=observer,
            observer_seed=sensor_seed,
            estimator=estimator,
        )
        bar.update(1)


def _fly_fast(config: CollectConfig, env, observer: ObservationModel, recorder: Recorder, bar) -> None:
    runner = OpenLoopRunner(env, config.sim_threads)
    for episodes in fast_chunks(config, runner.nthread):
        initial, actions, physics, sensor_seeds = open_loop_batch(config, env, episodes)
        runner.run(
            initial, actions, recorder, observer=observer, observer_seeds=sensor_seeds, physics=physics
        )
        bar.update(len(episodes))


def fast_chunks(config: CollectConfig, nthread: int) -> list[range]:
    """The fast path's episodes in the chunks it rolls out at once (progress and Ctrl-C act between)."""
    chunk = max(128, 16 * nthread)
    return [range(first, min(first + chunk, config.episodes)) for first in range(0, config.episodes, chunk)]


def open_loop_batch(
    config: CollectConfig, env, episodes: range
) -> tuple[np.ndarray, np.ndarray, list[PhysicsDraw], list[int]]:
    """(E, 12) initial states, (E, T, 4) requested actions (the controllers', before clipping), physics
    draws and sensor seeds of these episodes of an open-loop `config`, as the fast path flies them (the
    loop's seeds, episode by episode)."""
    initial, actions, physics, sensor_seeds = [], [], [], []
    for i in episodes:
        task_seed, controller_seed, sensor_seed = episode_seeds(config.seed, i)
        env.task.seed(task_seed)
        initial.append(env.task.initial_state())
        physics.append(env.task.draw_physics())  # after x_0, as the task's episode start draws it
        controller = make_controller(
            config.controller, env.task.robot, sigma=config.sigma, seed=controller_seed
        )
        actions.append(controller.open_loop(config.steps))
        sensor_seeds.append(sensor_seed)
    return np.stack(initial), np.stack(actions), physics, sensor_seeds
