"""The gymnasium adapter: every suite task registered, check_env clean, the same flights as dm_control."""

from __future__ import annotations

import importlib
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")  # the gym extra; scripts/setup.sh installs it

from gymnasium.utils.env_checker import check_env  # noqa: E402

import mjlearn.gym as mjgym  # noqa: E402
from mjlearn import suite  # noqa: E402
from mjlearn.controllers.pid import PIDController  # noqa: E402
from mjlearn.errors import UnknownNameError  # noqa: E402
from mjlearn.loop import BaseCallback, run_episode  # noqa: E402
from mjlearn.render import render_frame  # noqa: E402
from mjlearn.robots import load_robot  # noqa: E402

UNBOUNDED = "observation space m"  # gymnasium warns that the dm_env specs' Box is unbounded; nothing else


def test_every_suite_task_has_an_id():
    assert set(mjgym.ENV_IDS.values()) == set(suite.ALL_TASKS)
    assert mjgym.env_id("crazyflie", "hover") == "mjlearn/CrazyflieHover-v0"
    assert mjgym.env_id("ionocraft", "fly-out") == "mjlearn/IonocraftFlyOut-v0"
    assert mjgym.env_id("crazyflie_real", "hover") == "mjlearn/CrazyflieRealHover-v0"
    assert {"mjlearn/CrazyflieHover-v0", "mjlearn/IonocraftHover-v0"} <= set(gymnasium.registry)


@pytest.mark.parametrize("name", sorted(mjgym.ENV_IDS))
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_for_every_id(name, render_mode):
    env = gymnasium.make(name, render_mode=render_mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    others = [str(w.message) for w in caught if UNBOUNDED not in str(w.message)]
    assert not others, others
    env.close()


class States(BaseCallback):
    def on_episode_start(self, env, observation) -> None:
        self.states = [observation["state"]]

    def after_control_step(self, transition) -> None:
        self.states.append(transition.next_observation["state"])


@pytest.mark.parametrize("robot", ["crazyflie", "ionocraft"])
def test_the_pid_flies_the_same_trajectory_through_gymnasium_as_through_dm_control(robot):
    spec = load_robot(robot)
    seconds = 100 * spec.control_dt
    env = gymnasium.make(mjgym.env_id(robot, "hover"), time_limit=seconds)
    pid = PIDController(spec)
    pid.reset()
    observation, _ = env.reset(seed=11)
    flown, rewards, terminated, truncated = [observation[:12]], [], False, False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(pid.act({"state": observation[:12]}))
        flown.append(observation[:12])
        rewards.append(reward)
    assert truncated and not terminated and info["end_reason"] == "time_limit"
    dm_env = suite.load(
        robot, "hover", task_kwargs={"random": 11}, environment_kwargs={"time_limit": seconds}
    )
    states = States()
    record = run_episode(dm_env, PIDController(spec), [states])
    assert record.end_reason == "time_limit" and len(flown) == record.steps + 1 == 101
    np.testing.assert_array_equal(np.stack(flown), np.stack(states.states))
    assert sum(rewards) == pytest.approx(record.total_reward, rel=1e-12)


def test_reset_seeds_like_task_kwargs_random_and_later_resets_continue_the_stream():
    env = gymnasium.make("mjlearn/CrazyflieHover-v0")
    first = env.reset(seed=3)[0]
    second = env.reset()[0]
    dm_env = suite.load("crazyflie", "hover", task_kwargs={"random": 3})
    np.testing.assert_array_equal(first[:12], dm_env.reset().observation["state"])
    np.testing.assert_array_equal(second[:12], dm_env.reset().observation["state"])
    np.testing.assert_array_equal(env.reset(seed=3)[0], first)


def test_a_task_ending_is_terminated_with_its_reason_and_the_observation_is_documented():
    env = gymnasium.make("mjlearn/CrazyflieHover-v0", observation_keys=("state", "gyro"))
    unwrapped = env.unwrapped
    assert unwrapped.observation_names[:3] == ("x", "y", "z") and unwrapped.observation_names[-3:] == (
        "gx",
        "gy",
        "gz",
    )
    assert env.observation_space.shape == (15,)
    np.testing.assert_array_equal(env.action_space.high, load_robot("crazyflie").ctrl_high)
    env.reset(seed=0)
    lopsided = np.array([0.149, 0.0, 0.0, 0.149])  # two rotors on one side: it flips over
    for _ in range(200):
        observation, _, terminated, truncated, info = env.step(lopsided)
        if terminated or truncated:
            break
    assert terminated and not truncated and info["end_reason"] in ("tilt", "left_box")
    with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):  # not a silent new episode
        env.step(lopsided)
    with pytest.raises(gymnasium.error.ResetNeeded, match="none was reset yet"):  # unwrapped, never reset
        gymnasium.make("mjlearn/CrazyflieHover-v0").unwrapped.step(lopsided)
    env.reset(seed=1)
    assert not env.step(lopsided)[2]  # a reset starts the next one
    full = gymnasium.make("mjlearn/IonocraftHover-v0")
    assert full.observation_space.shape == (22,) and full.unwrapped.observation_names[-4:] == (
        "qw",
        "qx",
        "qy",
        "qz",
    )


def test_render_is_the_headless_renderers_frame_of_the_same_state():
    env = gymnasium.make("mjlearn/CrazyflieHover-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=2)
    env.step(load_robot("crazyflie").hover_thrust)
    frame = env.render()
    physics = env.unwrapped.dm_env.physics
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    np.testing.assert_array_equal(frame, render_frame(physics.model.ptr, physics.data.ptr, "track", 160, 120))
    env.close()
    env.close()  # closing twice is harmless


def test_bad_names_list_what_exists():
    with pytest.raises(UnknownNameError, match="mjlearn/CrazyflieHover-v0"):
        mjgym.make("mjlearn/CrazyflyHover-v0")
    with pytest.raises(UnknownNameError, match="state"):
        gymnasium.make("mjlearn/CrazyflieHover-v0", observation_keys=("pose",))
    with pytest.raises(UnknownNameError, match="rgb_array"):
        mjgym.FlyerEnv(render_mode="human")
    assert mjgym.make("mjlearn/IonocraftHover-v0").unwrapped.robot.name == "ionocraft"


def test_without_gymnasium_the_import_says_which_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "mjlearn.gym")
    with pytest.raises(ImportError, match=r'pip install "mjlearn\[gym\]"'):
        importlib.import_module("mjlearn.gym")
