"""Fuzzing the loop: random, extreme, NaN and inf actions from random initial states never crash it."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from mjlearn.robots import load_robot
from mjlearn.sim.loop import END_REASONS, run_episode
from mjlearn.suite.flyer import Environment, Hover, Physics

EPISODES = 150  # per robot
STEPS = 25  # control steps per episode at most


class WildStart(Hover):
    """Hover, but starting anywhere: any attitude, fast, spinning, sometimes absurdly so."""

    def initial_state(self) -> np.ndarray:
        rng, robot = self.random, self.robot
        box = np.asarray(robot.params["flight_box"])
        x0 = np.zeros(12)
        x0[0:3] = self.target + rng.uniform(-1.2, 1.2, 3) * box
        x0[3:6] = rng.normal(0.0, 10.0, 3) * robot.param("length_scale") * 10.0 ** rng.randint(0, 4)
        x0[6:9] = rng.uniform(-np.pi, np.pi, 3) * np.array([1.0, 0.5, 1.0])
        x0[9:12] = rng.normal(0.0, 50.0, 3) * 10.0 ** rng.randint(0, 4)
        return x0


class Fuzzer:
    """Actions in range, far out of range, NaN, +inf or -inf, chosen at random each step."""

    def __init__(self, robot, seed: int):
        self.robot, self.rng = robot, np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, observation) -> np.ndarray:
        kind = self.rng.integers(0, 10)
        action = self.rng.uniform(self.robot.ctrl_low, self.robot.ctrl_high)
        if kind == 0:
            action[self.rng.integers(0, 4)] = np.nan
        elif kind == 1:
            action[self.rng.integers(0, 4)] = self.rng.choice([np.inf, -np.inf])
        elif kind in (2, 3):
            action = action * self.rng.choice([-1e9, -1.0, 1e3, 1e9])
        return action


@pytest.mark.parametrize("robot_name", ["crazyflie", "ionocraft"])
def test_no_exception_escapes_and_every_end_is_recorded(robot_name):
    robot = load_robot(robot_name)
    env = Environment(
        Physics.from_xml_path(str(robot.xml_path)),
        WildStart(robot, random=0),
        control_timestep=robot.control_dt,
        time_limit=STEPS * robot.control_dt,
    )
    reasons = collections.Counter()
    clipped = 0
    for episode in range(EPISODES):
        env.task.seed(episode)
        record = run_episode(env, Fuzzer(robot, seed=episode))
        assert record.end_reason in END_REASONS
        assert 0 <= record.steps <= STEPS
        assert np.isfinite(record.total_reward)
        if record.end_reason == "invalid_action":
            assert "finite" in record.message
        clipped += record.clipped_actions
        reasons[record.end_reason] += 1
    # the fuzzer reaches the interesting ends, not only one of them
    assert reasons["invalid_action"] > 0
    assert reasons["tilt"] + reasons["left_box"] > 0
    assert reasons["physics_divergence"] > 0
    assert clipped > 0
    assert sum(reasons.values()) == EPISODES
