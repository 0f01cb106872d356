"""The fast path gives the loop's dataset for the same initial states and actions."""

import numpy as np
import pytest
from mujoco import rollout as mj_rollout

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn import suite
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import CollectConfig, collect, fast_chunks, open_loop_batch
from mjlearn.robots.state import state_from_qpos_qvel
from mjlearn.sim.loop import run_episode
from mjlearn.sim.open_loop_episodes import OpenLoopRunner
from mjlearn.sim.recorder import Recorder
from mjlearn.sim.sensors import ObservationModel


class Replay:
    """Plays back a fixed action sequence."""

    def __init__(self, actions):
        self.actions = actions

    def reset(self):
        self.t = 0

    def act(self, observation):
        self.t += 1
        return self.actions[self.t - 1]


def both_ways(robot, initial_states, actions, observer_spec=("full", 0.0, None), nthread=2):
    """Datasets of the loop and of the fast path from the same initial states and actions."""
    env = suite.load(robot, "hover")
    steps = actions.shape[1]
    loop, fast = Recorder(), Recorder()
    for e, (x0, u) in enumerate(zip(initial_states, actions)):
        env.task.initial_state = lambda x0=x0: x0  # the loop's episode starts exactly at x0
        observer = ObservationModel(*observer_spec)
        run_episode(
            env, Replay(u), [loop], seconds=steps * env.control_timestep(), observer=observer, observer_seed=e
        )
    del env.task.initial_state
    runner = OpenLoopRunner(env, nthread)
    records = runner.run(
        initial_states,
        actions,
        fast,
        observer=ObservationModel(*observer_spec),
        observer_seeds=range(len(actions)),
    )
    return loop.dataset(), fast.dataset(), loop.records, records


def assert_same(a, b):
    for name in ("states", "observations", "actions", "lengths"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.meta.end_reasons == b.meta.end_reasons


def initial_states(robot, n, seed):
    env = suite.load(robot, "hover", task_kwargs={"random": seed})
    return np.stack([env.task.initial_state() for _ in range(n)])


def test_fast_path_equals_loop_for_identical_actions_and_initial_states():
    robot = "ionocraft"
    x0 = initial_states(robot, 3, seed=1)
    controller = make_controller("random", suite.load(robot, "hover").task.robot, seed=2)
    actions = np.stack([controller.open_loop(30) for _ in range(3)])
    loop, fast, loop_records, fast_records = both_ways(robot, x0, actions, ("imu", 0.01, 250.0))
    assert_same(loop, fast)
    assert [r.steps for r in fast_records] == [30, 30, 30]


def test_fast_path_truncates_episodes_where_the_task_ends_them():
    robot = "crazyflie"
    x0 = initial_states(robot, 4, seed=0)
    controller = make_controller("uniform", suite.load(robot, "hover").task.robot, seed=0)
    actions = np.stack([controller.open_loop(40) for _ in range(4)])
    actions[0] = suite.load(robot, "hover").task.robot.hover_thrust  # one that lasts
    actions[1, :, :2] *= 1.5  # out of range: clipped and counted
    loop, fast, loop_records, fast_records = both_ways(robot, x0, actions, ("x,roll,gz,az", 0.0, None))
    assert_same(loop, fast)
    reasons = fast.meta.end_reasons
    assert reasons[0] == "time_limit" and set(reasons[1:]) <= {"tilt", "left_box"}
    assert all(n < 40 for n in fast.lengths[1:])
    assert [r.clipped_actions for r in loop_records] == [r.clipped_actions for r in fast_records]


def test_diverged_or_escaped_robots_end_the_episode_as_in_the_loop():
    robot = "crazyflie"
    x0 = initial_states(robot, 3, seed=0)
    x0[1, 3] = 1e12  # MuJoCo refuses this velocity at the first step
    x0[2, 0] = 2.05  # just inside the 2 m flight box, flying out at 1 m/s
    x0[2, 3:6] = (1.0, 0.0, 0.0)
    hover = suite.load(robot, "hover").task.robot.hover_thrust
    actions = np.broadcast_to(hover, (3, 5, 4)).copy()
    loop, fast, loop_records, fast_records = both_ways(robot, x0, actions)
    assert_same(loop, fast)
    assert [r.end_reason for r in fast_records] == ["time_limit", "physics_divergence", "left_box"]
    assert fast.lengths.tolist() == [5, 0, 1]


def _hovering_rollout(episodes: int, steps: int = 4):
    """A runner and the rollout it would record of `episodes` hovering at the target for `steps`
    control steps (the clock advancing each physics step), for `_ends` to judge once edited."""
    env = suite.load("crazyflie", "hover")
    runner = OpenLoopRunner(env, 1)
    starts, _ = runner.start(initial_states("crazyflie", episodes, seed=0))
    physics_states = np.repeat(starts[:, None], steps * runner.n_sub, axis=1)
    physics_states[..., 0] = env.physics.timestep() * np.arange(1, steps * runner.n_sub + 1)
    states = np.zeros((episodes, steps, 12))
    states[..., 2] = env.task.target[2]
    return runner, starts, physics_states, states


def test_a_reset_inside_the_rollout_drops_the_control_step_it_happened_in():
    runner, starts, physics_states, states = _hovering_rollout(2)
    dt = runner.physics.timestep()
    physics_states[1, 25:, 0] -= 25 * dt  # MuJoCo reset episode 1's data in physics step 26
    lengths, reasons, diverged = runner._ends(states, starts, physics_states)
    assert lengths.tolist() == [4, 2] and reasons.tolist() == ["time_limit", "physics_divergence"]
    assert diverged.tolist() == [False, True]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_state_that_is_not_finite_drops_the_control_step_it_happened_in(bad):
    runner, starts, physics_states, states = _hovering_rollout(3)
    n_sub = runner.n_sub
    physics_states[1, 2 * n_sub + 1, 9] = bad  # episode 1: a velocity in control step 3's second physics step
    physics_states[2, n_sub - 1, 3:5] = (np.inf, -np.inf)  # episode 2: two that would cancel, step 1
    lengths, reasons, diverged = runner._ends(states, starts, physics_states)
    assert lengths.tolist() == [4, 2, 0]
    assert reasons.tolist() == ["time_limit", "physics_divergence", "physics_divergence"]
    assert diverged.tolist() == [False, True, True]


@pytest.mark.parametrize("controller", ["random", "uniform"])
def test_fast_collection_is_the_loop_collection(controller):
    config = CollectConfig(robot="crazyflie", controller=controller, episodes=5, steps=25, obs="imu", seed=8)
    slow, slow_summary = collect(config)
    fast, fast_summary = collect(CollectConfig(**{**config.__dict__, "fast": True, "sim_threads": 2}))
    assert_same(slow, fast)
    assert (
        slow_summary.early_ends == fast_summary.early_ends and slow_summary.transitions == fast.n_transitions
    )


def test_fast_path_refuses_closed_loop_controllers_and_bad_shapes():
    with pytest.raises(ConfigError, match="open-loop"):
        CollectConfig(controller="pid-noise", fast=True)
    env = suite.load("ionocraft", "hover")
    with pytest.raises(ConfigError, match="initial states"):
        OpenLoopRunner(env, 1).run(np.zeros((2, 12)), np.zeros((3, 5, 4)), Recorder())


@pytest.mark.parametrize("robot", ["ionocraft", "crazyflie_real"])  # one model, one per episode
def test_raw_rollout_of_the_batch_inputs_flies_the_collection(robot):
    """What the benchmark's reference rolls out (`open_loop_batch`, then `OpenLoopRunner.inputs`) is
    the fast collection's own physics: its recorded states, to the bit."""
    config = CollectConfig(robot=robot, episodes=6, steps=20, fast=True, sim_threads=2, seed=3)
    dataset, _ = collect(config)
    env = suite.load(robot, config.task)
    runner = OpenLoopRunner(env, 2)
    (chunk,) = fast_chunks(config, runner.nthread)
    initial, actions, physics, _ = open_loop_batch(config, env, chunk)
    batch = runner.inputs(initial, actions, physics)
    assert runner.randomises == (robot == "crazyflie_real") == isinstance(batch.models, list)
    with mj_rollout.Rollout(nthread=2) as rollout:
        physics_states, _ = rollout.rollout(batch.models, runner.datas, batch.start_states, batch.control_seq)
    boundary = physics_states[:, np.arange(1, config.steps + 1) * runner.n_sub - 1]
    states = state_from_qpos_qvel(boundary[..., runner._qpos], boundary[..., runner._qvel])
    for e in range(config.episodes):
        recorded = dataset.episode(e)[0]  # (n + 1, 12) states from the start
        assert np.array_equal(recorded[1:], states[e, : len(recorded) - 1])
