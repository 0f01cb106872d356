"""The task contract, for every entry of ALL_TASKS: dm_env's own conformance tests, seeding, rewards,
and episodes that end with discount 0 and a recorded reason."""

from __future__ import annotations

import math

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from mjlearn import suite
from mjlearn.controllers.pid import PIDController
from mjlearn.sim.loop import BaseCallback, run_episode


def _falling_steps(env) -> int:
    """Control steps of free fall (zero thrust) that surely leave the flight box, plus one."""
    robot = env.task.robot
    drop = min(robot.param("hover_height"), robot.params["flight_box"][2])
    return math.ceil(1.5 * math.sqrt(2 * drop / robot.gravity) / robot.control_dt) + 1


def _conformance_case(robot: str, task: str) -> type:
    class Case(test_utils.EnvironmentTestMixin, absltest.TestCase):
        def make_object_under_test(self):
            return suite.load(robot, task, task_kwargs={"random": 0})

        def make_action_sequence(self):
            """Zero thrust: the robot falls out of its box, so the sequence crosses an episode's end."""
            low = self.environment.action_spec().minimum
            for _ in range(_falling_steps(self.environment)):
                yield low.copy()

    Case.__name__ = Case.__qualname__ = f"TestConformance_{robot}_{task.replace('-', '_')}"
    return Case


for _robot, _task in suite.ALL_TASKS:
    _case = _conformance_case(_robot, _task)
    globals()[_case.__name__] = _case
del _case


@pytest.fixture(params=suite.ALL_TASKS, ids=lambda rt: f"{rt[0]}-{rt[1]}")
def robot_task(request) -> tuple[str, str]:
    return request.param


def _pid_states(robot: str, task: str, seed: int, steps: int) -> np.ndarray:
    env = suite.load(robot, task, task_kwargs={"random": seed})
    controller = PIDController(env.task.robot, target=env.task.target)
    timestep = env.reset()
    states = [timestep.observation["state"]]
    for _ in range(steps):
        timestep = env.step(controller.act(timestep.observation))
        states.append(timestep.observation["state"])
    return np.array(states)


def test_observations_finite_and_match_spec(robot_task) -> None:
    env = suite.load(*robot_task, task_kwargs={"random": 3})
    spec = env.observation_spec()
    timestep = env.reset()
    rng = np.random.default_rng(0)
    robot = env.task.robot
    for _ in range(20):
        assert set(timestep.observation) == set(spec)
        for key, value in timestep.observation.items():
            spec[key].validate(value)
            assert np.all(np.isfinite(value)), key
        timestep = env.step(robot.hover_thrust + rng.normal(0, 0.02, 4) * robot.hover_thrust)
        assert 0.0 <= timestep.reward <= 1.0
        if timestep.last():  # 20 noisy 10 ms steps can tip a realistic Ionocraft over
            break


def test_same_seed_same_trajectory_different_seed_different_start(robot_task) -> None:
    first = _pid_states(*robot_task, seed=7, steps=30)
    np.testing.assert_array_equal(first, _pid_states(*robot_task, seed=7, steps=30))
    starts = [
        suite.load(*robot_task, task_kwargs={"random": s}).reset().observation["state"] for s in range(4)
    ]
    for i in range(4):
        for j in range(i):
            assert not np.allclose(starts[i], starts[j])


def test_reward_in_unit_interval_under_random_thrusts(robot_task) -> None:
    env = suite.load(*robot_task, task_kwargs={"random": 1})
    low, high = env.action_spec().minimum, env.action_spec().maximum
    rng = np.random.default_rng(1)
    timestep = env.reset()
    rewards = []
    for _ in range(300):
        if timestep.last():
            timestep = env.reset()
        timestep = env.step(rng.uniform(low, high))
        if timestep.reward is not None:
            rewards.append(timestep.reward)
    assert rewards and min(rewards) >= 0.0 and max(rewards) <= 1.0


def _run_until_last(env, action) -> dm_env.TimeStep:
    timestep = env.reset()
    for _ in range(10_000):
        timestep = env.step(action)
        if timestep.last():
            return timestep
    raise AssertionError("episode did not end")


def test_falling_ends_with_left_box(robot_task) -> None:
    env = suite.load(*robot_task, task_kwargs={"random": 0})
    timestep = _run_until_last(env, env.action_spec().minimum)
    assert timestep.discount == 0.0 and env.task.end_reason == "left_box"


def test_tipping_ends_with_tilt(robot_task) -> None:
    env = suite.load(*robot_task, task_kwargs={"random": 0})
    robot = env.task.robot
    action = np.array([robot.ctrl_high[0], robot.ctrl_high[1], 0.0, 0.0])  # back rotors only: pitch over
    timestep = _run_until_last(env, action)
    assert timestep.discount == 0.0 and env.task.end_reason == "tilt"


class _Kick(BaseCallback):
    """Hits the robot with a velocity at episode start (a test's stand-in for a blow-up)."""

    def __init__(self, speed: float):
        self.speed = speed

    def on_episode_start(self, env, observation) -> None:
        env.physics.data.qvel[0:3] = self.speed  # linear only: a spin would end it by tilt first


@pytest.mark.parametrize(("speed", "reason"), [(1e30, "physics_divergence"), (1e3, "left_box")])
def test_divergence_is_recorded_not_raised(robot_task, speed: float, reason: str) -> None:
    env = suite.load(*robot_task, task_kwargs={"random": 0})
    controller = PIDController(env.task.robot, target=env.task.target)
    record = run_episode(env, controller, [_Kick(speed)], seconds=1.0)
    assert record.end_reason == reason and record.steps <= 1
    assert run_episode(env, controller, seconds=0.1).end_reason == "time_limit"  # usable afterwards


@pytest.mark.parametrize("name", ["crazyflie", "ionocraft"])  # a variant's motor spread would tip it
def test_touching_down_on_the_floor_ends_the_episode(name) -> None:
    """A robot that sinks slowly onto the floor rests there (z > 0 on its contacts): that is no flight."""
    env = suite.load(name, "hover", task_kwargs={"random": 0})
    robot = env.task.robot
    env.reset()
    bottom = max(robot.param("length_scale"), env.task.target[2] - robot.params["flight_box"][2])
    with env.physics.reset_context():  # level and at rest, a little above where the flight must end
        env.physics.data.qpos[0:7] = [0, 0, bottom + 0.02, 1, 0, 0, 0]
        env.physics.data.qvel[:] = 0
    for _ in range(10_000):
        timestep = env.step(0.9 * robot.hover_thrust)  # sinks at ~1 m/s^2
        if timestep.last():
            break
    assert timestep.discount == 0.0 and env.task.end_reason == "left_box"
    assert 0 < env.physics.position()[2] <= bottom


def test_every_start_lies_inside_the_hover_bound_and_inside_draws_are_kept() -> None:
    """A start beyond the hover bound fails before any controller acts: such draws are redrawn, and a
    draw already inside is the plain normal draw (most seeds start as they always did)."""
    from mjlearn.suite.flyer import START_BOUND_FRACTION, start_offset

    noise, bound = 0.05, 0.15  # the Crazyflie's: a 3-sigma bound, about 3 % of plain draws outside
    limit = START_BOUND_FRACTION * bound
    redrawn = kept = 0
    for seed in range(400):
        plain = np.random.RandomState(seed).normal(0.0, noise, 3)
        offset = start_offset(np.random.RandomState(seed), noise, bound)
        assert np.linalg.norm(offset) <= limit
        if np.linalg.norm(plain) <= limit:
            np.testing.assert_array_equal(offset, plain)
            kept += 1
        else:
            assert not np.array_equal(offset, plain)
            redrawn += 1
    assert redrawn > 0 and kept > redrawn  # both branches met
    wide = start_offset(np.random.RandomState(0), 10.0, bound)  # a noise far wider than the bound
    assert np.linalg.norm(wide) == pytest.approx(limit, rel=8 * np.finfo(float).eps)


def test_the_task_draws_its_starts_inside_the_bound() -> None:
    env = suite.load("crazyflie", "hover")
    task = env.task
    bound = task.robot.param("hover_bound")
    for seed in range(200):
        task.seed(seed)
        assert np.linalg.norm(task.initial_state()[0:3] - task.target) <= bound
