"""Flights per minute in lockstep (K = 8, 32 flights deciding in one batched plan) against one at a time
(K = 1, `run_episode`), for each robot's default MPC stack, measured in the same run; and each robot's
decision beside its arithmetic floor at this machine's matmul rate, with the flight's own median.

Each flight is the stack's MPC (experiments.flight.make_flight_controller: the robot's planner, N, T,
objective, offset-free correction, terminal cost and guide) on an MLP of the stack's architecture
fitted a little to the stack's own exploration data, flown from its own start with its own sensor
stream; the flights of a batch share the model (a study's seeds would each bring their own: the
stacked products cost the same). The K = 1, 8 and 32 measurements alternate, so load from other work
on the machine hits each alike.

`fits` (each robot's, the Ionocraft's also at the top): fits per minute of K models of the stack's
architecture, each with its own seed and split of the stack's exploration data (the default run's
episodes), one at a time (K = 1, `model.fit`, as `mjlearn run` fits) and K = 8, 32 in one stacked fit
(mjlearn.models.stacked, as a study's lockstep batch fits its seeds), at FIT_EPOCHS epochs (a fit's
time is proportional to its epochs: the default 300 take 15 times as long).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch

from mjlearn import suite
from mjlearn.bench.common import stack_exploration
from mjlearn.bench.mpc import matmul_gflops, one_torch_thread
from mjlearn.experiments.collect import task_options
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import make_flight_controller
from mjlearn.experiments.run import new_model
from mjlearn.models import make_model
from mjlearn.models.fused import FoldedNetwork
from mjlearn.models.stacked import fit_stacked
from mjlearn.mpc.lockstep import LockstepMPC
from mjlearn.sim.lockstep import run_lockstep
from mjlearn.sim.loop import Episode
from mjlearn.sim.sensors import ObservationModel

SIZES = (1, 8, 32)  # flights in lockstep
TARGET_K32 = 8.0  # the Ionocraft's flights per minute at K = 32 over K = 1 (issue #41)
FLIGHT_SECONDS = {"ionocraft": 0.3, "crazyflie": 2.0}  # quick: a sixth of these
FIT_EPOCHS = 20  # each fit's epochs in `fits` (quick: 2)


def _stack(robot_name: str, quick: bool):
    """The run config and an MLP of the stack's architecture fitted a little to its exploration data."""
    config = RunConfig(robot=robot_name, video=False).resolve()
    data = stack_exploration(robot_name, config, quick)
    options = {**dict(config.model_options), "epochs": 5 if quick else 20}
    model = make_model(config.model, robot_name, data.variables, **options)
    model.fit(data)
    return config, model


def _episodes(config: RunConfig, model, k: int, seconds: float) -> list[Episode]:
    """K flights of the stack from starts 0 .. K-1, each with its own controller and sensor stream."""
    robot = config.robot_spec()
    episodes = []
    for index in range(k):
        env = suite.load(
            config.robot,
            config.task,
            task_kwargs=task_options(robot, config.robot_seed),
            environment_kwargs={"time_limit": seconds},
        )
        env.task.seed(index)
        controller = make_flight_controller(config, robot, model, torch.device("cpu"))
        observer = ObservationModel.for_robot(robot, config.obs, config.noise)
        episodes.append(Episode(env, controller, observer=observer, observer_seed=index))
    return episodes


def _fly(episodes: list[Episode]) -> float:
    """Seconds of wall time to fly `episodes`: one at a time for one, else in lockstep."""
    start = time.perf_counter()
    if len(episodes) == 1:
        (episode,) = episodes
        episode.start()
        while not episode.done:
            episode.step(episode.controller.act(episode.view()))
        episode.record()
    else:
        run_lockstep(episodes, LockstepMPC([e.controller for e in episodes]))
    return time.perf_counter() - start


def flops_per_row(net: FoldedNetwork) -> int:
    """A fused rollout's multiply-adds x 2 per row and step: its first, hidden and last products."""
    products = [net.first, *net.hidden, net.last]
    return sum(2 * w.shape[-2] * w.shape[-1] for w in products)


def _robot(robot_name: str, quick: bool) -> dict:
    """Flights per minute at each K, their ratios to K = 1, and the decisions against their floor."""
    config, model = _stack(robot_name, quick)
    seconds = FLIGHT_SECONDS[robot_name] / (6 if quick else 1)
    rounds = 1 if quick else 2
    walls: dict[int, list[float]] = {k: [] for k in SIZES}
    decisions: dict[int, list[float]] = {k: [] for k in SIZES}
    _fly(_episodes(config, model, 1, seconds / 10))  # warm-up: first calls, buffers
    for _ in range(rounds):
        for k in SIZES:
            episodes = _episodes(config, model, k, seconds)
            walls[k].append(_fly(episodes))
            # each decision's share of its batch, over the flights: the batch's decision time / K
            decisions[k].append(
                float(np.median([ms for e in episodes for ms in e.controller.latencies_ms[2:]]))
            )
    rate = matmul_gflops(repeats=5)
    planner = make_flight_controller(config, config.robot_spec(), model, torch.device("cpu")).planner.config
    rows = planner.samples * planner.iterations + 1  # MPPI's chosen mean is scored once more
    floor_ms = 1e3 * flops_per_row(model.folded()) * rows * planner.horizon / (rate * 1e9)
    per_minute = {k: 60.0 * k / float(np.median(walls[k])) for k in SIZES}
    result: dict = {f"k{k}": per_minute[k] / per_minute[1] for k in SIZES[1:]}
    result |= {f"flights_per_min_k{k}": per_minute[k] for k in SIZES}
    result |= {
        "flight_seconds": seconds,
        "planner": config.planner,
        "samples": planner.samples,
        "horizon": planner.horizon,
        "matmul_gflops_f32": rate,
        "floor_ms": floor_ms,  # one flight's decision: its network's products at the matmul rate
        "decision_ms_k1": float(np.median(decisions[1])),  # the flight's own median, one at a time
        "floor_ratio_k1": float(np.median(decisions[1])) / floor_ms,
        "decision_ms_k32": float(np.median(decisions[32])),  # a flight's share of the batch of 32
        "floor_ratio_k32": float(np.median(decisions[32])) / floor_ms,
        "control_ms": 1e3 * config.robot_spec().control_dt,
        "rounds": rounds,
    }
    return result


def _fit_groups(config: RunConfig, data, k: int, epochs: int) -> list[tuple]:
    """K unfitted models of the stack, seeds 0 .. K-1, each with its split of `data`, as a run makes them."""
    options = tuple({**dict(config.model_options), "epochs": epochs}.items())
    return [
        new_model(dataclasses.replace(config, seed=seed, model_options=options), data, torch.device("cpu"))
        for seed in range(k)
    ]


def _fits(robot_name: str, quick: bool) -> dict:
    """Fits per minute at K = 1 (alone), 8 and 32 (stacked), and their ratios to K = 1."""
    config = RunConfig(robot=robot_name, video=False).resolve()
    episodes = 4 if quick else config.explore_episodes
    data = stack_exploration(robot_name, config, quick, episodes)
    epochs, rounds = (2, 1) if quick else (FIT_EPOCHS, 2)
    walls: dict[int, list[float]] = {k: [] for k in SIZES}
    _fit_groups(config, data, 1, 1)[0][0].fit(data)  # warm-up
    for _ in range(rounds):
        for k in SIZES:
            models, trains, validations = zip(*_fit_groups(config, data, k, epochs))
            start = time.perf_counter()
            if k == 1:
                models[0].fit(trains[0], validations[0])
            else:
                fit_stacked(models, trains, validations)
            walls[k].append(time.perf_counter() - start)
    per_minute = {k: 60.0 * k / float(np.median(walls[k])) for k in SIZES}
    result: dict = {f"k{k}": per_minute[k] / per_minute[1] for k in SIZES[1:]}
    result |= {f"fits_per_min_k{k}": per_minute[k] for k in SIZES}
    return result | {"epochs": epochs, "transitions": int(data.n_transitions), "rounds": rounds}


def lockstep_speedup(quick: bool = False) -> dict:
    """The Ionocraft's default stack's flights per minute at K = 8 and 32 over K = 1 (`k8`, `k32`), the
    Crazyflie's beside them under its own key, with each robot's figures and fits per minute (`fits`;
    see the module docstring)."""
    with one_torch_thread():
        ionocraft = _robot("ionocraft", quick) | {"fits": _fits("ionocraft", quick)}
        crazyflie = _robot("crazyflie", quick) | {"fits": _fits("crazyflie", quick)}
    return {
        "k8": ionocraft["k8"],
        "k32": ionocraft["k32"],
        "target_k32": TARGET_K32,
        "fits": ionocraft["fits"],
        "ionocraft": ionocraft,
        "crazyflie": crazyflie,
        "torch_threads": 1,
    }
