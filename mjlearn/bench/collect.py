"""Speed of data collection: the episode loop and the fast path, each beside its bare reference.

- `loop_vs_dm_control`: control steps/s of `run_episode` with a controller and a Recorder over a
  bare dm_control `env.step` loop (constant hover thrust) on the same task (target >= 0.9).
- `loop_vs_mj_step`: physics steps/s of the loop over a bare Python loop of `mujoco.mj_step`.
- `fastpath_vs_rollout`: physics steps/s of fast-path collection (seeds, actions, rollout, states,
  sensors, termination, Dataset) over raw `mujoco.rollout` of the same start states and thrusts on the
  same threads (target >= 0.8).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjlearn import suite
from mjlearn.bench.timing import measure
from mjlearn.controllers.exploration import RandomController
from mjlearn.experiments.collect import CollectConfig, collect, fast_chunks, open_loop_batch
from mjlearn.sim.loop import run_episode
from mjlearn.sim.open_loop_episodes import OpenLoopRunner
from mjlearn.sim.recorder import Recorder

ROBOT = "ionocraft"  # Table I's robot: 10 physics steps per control step
EPISODE_STEPS = 100  # control steps per episode (Table I)


def _fly_loop(env, episodes: int):
    """A function flying `episodes` recorded random-exploration episodes in the loop; it returns the steps."""
    robot = env.task.robot

    def fly() -> int:
        recorder = Recorder()
        for i in range(episodes):
            env.task.seed(i)
            run_episode(
                env, RandomController(robot, seed=i), [recorder], seconds=EPISODE_STEPS * robot.control_dt
            )
        return sum(r.steps for r in recorder.records)

    return fly


def _paired(fast, slow, work_fast: float, work_slow: float, repeats: int) -> dict:
    """Rates of two measurements taken in alternation, in ABBA order (`repeats` even: as many pairs
    each way): load on a shared machine, and whatever the second of a pair inherits from the first
    (caches, the allocator), hit both alike.

    The ratio is the median of the per-pair ratios; each side also gets its timing summary.
    """
    fast(), slow()  # warm-up
    pairs = []  # (fast, slow) timings, every other pair measured slow first
    for i in range(repeats):
        order = (slow, fast) if i % 2 else (fast, slow)
        timings = [measure(f, repeats=1, warmup=0) for f in order]
        pairs.append(tuple(reversed(timings)) if i % 2 else tuple(timings))
    ratios = np.array([(work_fast / f["median_s"]) / (work_slow / s["median_s"]) for f, s in pairs])
    times_fast = np.array([f["median_s"] for f, _ in pairs])
    times_slow = np.array([s["median_s"] for _, s in pairs])
    return {
        "ratio": float(np.median(ratios)),
        "ratio_spread": float((ratios.max() - ratios.min()) / np.median(ratios)),
        "rate": float(work_fast / np.median(times_fast)),
        "reference_rate": float(work_slow / np.median(times_slow)),
        "repeats": repeats,
    }


def loop_vs_dm_control(quick: bool = False) -> dict:
    """Control steps/s of the loop (random controller + Recorder) over bare `env.step`."""
    env = suite.load(ROBOT, "hover")
    episodes = 3 if quick else 20
    fly = _fly_loop(env, episodes)
    hover = env.task.robot.hover_thrust

    def bare() -> None:
        for i in range(episodes):
            env.task.seed(i)
            env.reset()
            for _ in range(EPISODE_STEPS):
                if env.step(hover).last():
                    break

    result = _paired(fly, bare, fly(), episodes * EPISODE_STEPS, repeats=6 if quick else 10)
    return {**result, "unit": "control steps/s", "target": 0.9}


def loop_vs_mj_step(quick: bool = False) -> dict:
    """Physics steps/s of the loop over a bare Python `mujoco.mj_step` loop."""
    env = suite.load(ROBOT, "hover")
    robot = env.task.robot
    episodes = 3 if quick else 20
    fly = _fly_loop(env, episodes)
    model = robot.model()
    data = mujoco.MjData(model)
    n = episodes * EPISODE_STEPS * robot.n_substeps

    def bare() -> None:
        mujoco.mj_resetDataKeyframe(model, data, 0)
        for _ in range(n):
            mujoco.mj_step(model, data)

    result = _paired(fly, bare, fly() * robot.n_substeps, n, repeats=6 if quick else 10)
    return {**result, "unit": "physics steps/s"}


def fastpath_vs_rollout(quick: bool = False) -> dict:
    """Physics steps/s of `collect(fast=True)` over raw `mujoco.rollout` of the very same work: the
    fast path's own start states and per-physics-step thrusts, all episodes in one call, same threads.

    Both rates count every physics step simulated (`physics_steps`: each episode to its last step, where
    the collection keeps only the steps before an early end, and the one step more it takes for the last
    sensor readings); before 2026-12-14 the fast side counted its recorded steps only."""
    episodes = 128 if quick else 256
    nthread = os.cpu_count() or 1
    config = CollectConfig(
        robot=ROBOT, episodes=episodes, steps=EPISODE_STEPS, fast=True, sim_threads=nthread
    )
    env = suite.load(ROBOT, config.task)
    runner = OpenLoopRunner(env, nthread)
    batches = [
        runner.inputs(*open_loop_batch(config, env, chunk)[:3]) for chunk in fast_chunks(config, nthread)
    ]
    models = [m for b in batches for m in b.models] if runner.randomises else runner.model
    starts = np.concatenate([b.start_states for b in batches])
    controls = np.concatenate([b.control_seq for b in batches])

    def raw() -> None:
        with mj_rollout.Rollout(nthread=nthread) as rollout:
            rollout.rollout(models, runner.datas, starts, controls)

    fast = lambda: collect(config)  # noqa: E731
    physics_steps = controls.shape[0] * controls.shape[1]  # both sides step every episode to its end
    result = _paired(fast, raw, physics_steps, physics_steps, repeats=6 if quick else 8)
    return {
        **result,
        "unit": "physics steps/s",
        "physics_steps": physics_steps,
        "target": 0.8,
        "threads": nthread,
    }
