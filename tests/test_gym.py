"""The gymnasium adapter: every suite task registered (thrust-space and normalised ids), check_env clean,
the same flights as dm_control, the RL interface's scaling, bounds and dense reward, and on the realistic
variants what the sensors give, not the simulator's truth."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")  # the gym extra; scripts/setup.sh installs it

from gymnasium.utils.env_checker import check_env  # noqa: E402

import mjlearn.gym as mjgym  # noqa: E402
from mjlearn import suite  # noqa: E402
from mjlearn.controllers.pid import PIDController  # noqa: E402
from mjlearn.errors import ConfigError, UnknownNameError  # noqa: E402
from mjlearn.gym.rewards import DenseReward  # noqa: E402
from mjlearn.gym.spaces import ThrustScale  # noqa: E402
from mjlearn.robots import load_robot  # noqa: E402
from mjlearn.robots.state import STATE_NAMES  # noqa: E402
from mjlearn.sim.loop import BaseCallback, run_episode  # noqa: E402
from mjlearn.sim.render import render_frame  # noqa: E402
from mjlearn.suite.objectives import make_objective  # noqa: E402

UNBOUNDED = "observation space m"  # gymnasium warns that the dm_env specs' Box is unbounded; nothing else


def test_every_suite_task_has_an_id():
    assert set(mjgym.ENV_IDS.values()) == set(suite.ALL_TASKS) == set(mjgym.NORMALIZED_IDS.values())
    assert mjgym.env_id("crazyflie_real", "hover", normalized=True) == "mjlearn/CrazyflieRealHoverNorm-v0"
    assert set(mjgym.NORMALIZED_IDS) <= set(gymnasium.registry)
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


@pytest.mark.parametrize("name", sorted(mjgym.NORMALIZED_IDS))
def test_check_env_passes_for_every_normalised_id(name):
    env = gymnasium.make(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    others = [str(w.message) for w in caught if UNBOUNDED not in str(w.message)]  # velocities, rates
    assert not others, others
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert env.observation_space.dtype == np.float32 and env.unwrapped.reward_type == "dense"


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


def test_normalised_actions_map_zero_to_hover_and_one_to_a_band_symmetric_about_it():
    for robot in ("crazyflie", "ionocraft"):
        spec = load_robot(robot)
        scale = ThrustScale.for_robot(spec)
        np.testing.assert_array_equal(scale.thrust(np.zeros(4)), spec.hover_thrust)
        top, bottom = scale.thrust(np.ones(4)), scale.thrust(-np.ones(4))
        assert np.all(bottom >= spec.ctrl_low) and np.all(top <= spec.ctrl_high)  # inside the range
        assert np.all((top == spec.ctrl_high) | (bottom == spec.ctrl_low))  # touching one end
        np.testing.assert_allclose(top - spec.hover_thrust, spec.hover_thrust - bottom, rtol=1e-15)
    env = gymnasium.make("mjlearn/CrazyflieHoverNorm-v0")
    physics = env.unwrapped.dm_env.physics
    env.reset(seed=0)
    action = np.array([0.5, -0.5, 1.0, 0.0], np.float32)
    env.step(action)  # an ideal robot: the thrusts act in the step they are decided
    np.testing.assert_allclose(physics.data.ctrl, scale_of("crazyflie").thrust(action), rtol=1e-15)
    with pytest.raises(ConfigError, match="room around hover"):
        ThrustScale(np.full(4, 0.1), np.array([0.1, 0.1, 0.0, 0.1]))


def scale_of(robot: str) -> ThrustScale:
    return ThrustScale.for_robot(load_robot(robot))


def test_a_normalised_id_flies_the_raw_ids_flight_in_float32():
    raw, norm = gymnasium.make("mjlearn/IonocraftHover-v0"), gymnasium.make("mjlearn/IonocraftHoverNorm-v0")
    first, _ = raw.reset(seed=4)
    assert np.array_equal(norm.reset(seed=4)[0], first.astype(np.float32))
    scale = scale_of("ionocraft")
    for a in np.random.default_rng(0).uniform(-1, 1, (20, 4)):
        observation = raw.step(scale.thrust(a))[0]
        assert np.array_equal(norm.step(a)[0], observation.astype(np.float32))


def test_normalised_observations_are_bounded_where_physics_bounds_them_and_clipped_at_the_end():
    env = gymnasium.make("mjlearn/CrazyflieHoverNorm-v0")
    space, names = env.observation_space, env.unwrapped.observation_names
    bounded = {name: (float(lo), float(hi)) for name, lo, hi in zip(names, space.low, space.high)}
    assert bounded["x"] == (-2.0, 2.0) and bounded["z"] == (0.0, 3.5)  # box 2 x 2 x 2.5 about z = 1
    assert bounded["pitch"] == pytest.approx((-np.pi / 2, np.pi / 2)) and bounded["qw"] == (-1.0, 1.0)
    assert bounded["vx"] == (-np.inf, np.inf) and bounded["gx"] == (-np.inf, np.inf)
    env.reset(seed=0)
    terminated = False
    while not terminated:  # full thrust: it climbs out of the top of the box
        observation, _, terminated, truncated, info = env.step(np.ones(4, np.float32))
        assert not truncated and observation in space
    assert info["end_reason"] == "left_box" and env.unwrapped.true_state()[2] > 3.5
    assert observation[names.index("z")] == np.float32(3.5)  # the terminal observation, clipped


def test_the_dense_reward_is_minus_the_mpc_objectives_cost_and_a_crash_pays_the_rest_of_the_episode():
    spec = load_robot("crazyflie")
    objective = make_objective("hover", spec, STATE_NAMES, target=[0.0, 0.0, spec.param("hover_height")])
    env = gymnasium.make("mjlearn/CrazyflieHoverNorm-v0", time_limit=50 * spec.control_dt)
    env.reset(seed=1)
    action = np.array([0.3, 0.3, 0.2, 0.3], np.float32)
    _, reward, *_ = env.step(action)
    state, thrust = env.unwrapped.true_state(), scale_of("crazyflie").thrust(action)
    cost = objective.per_step(torch_row(state), torch_row(thrust))
    assert reward == pytest.approx(-float(cost[0, 0]), rel=1e-12) and reward < 0
    assert gymnasium.make("mjlearn/CrazyflieHover-v0").unwrapped.reward_type == "tolerance"
    returns = {}
    for name, pilot in (("pid", PIDController(spec)), ("crash", None)):
        env = gymnasium.make(
            "mjlearn/CrazyflieHover-v0", reward_type="dense", time_limit=50 * spec.control_dt
        )
        observation, _ = env.reset(seed=1)
        total, steps, done = 0.0, 0, False
        while not done:
            thrust = pilot.act({"state": observation[:12]}) if pilot else np.array([0.149, 0, 0, 0.149])
            observation, reward, terminated, truncated, info = env.step(thrust)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        returns[name] = total
        if pilot is None:  # the last reward: the final step's cost for it and for each step left
            state = env.unwrapped.true_state()
            last = float(objective.per_step(torch_row(state), torch_row(spec.clip(thrust)))[0, 0])
            crash = DenseReward(spec, "hover", spec.hover_position).crash_cost
            assert terminated and reward == pytest.approx(
                -(last + (50 - steps) * max(last, crash)), rel=1e-12
            )
    assert returns["pid"] > returns["crash"]  # ending early is no way out of the cost
    fly_out = DenseReward(spec, "fly-out", np.array([0.0, 0.0, spec.param("hover_height")]))
    far = np.zeros(12)
    far[0:3] = [1.9, 0.0, spec.param("hover_height")]  # level, at height, near the box's wall: cost < 0
    assert fly_out.cost(far, spec.hover_thrust) < 0
    assert fly_out(far, spec.hover_thrust, steps_left=100) == -fly_out.cost(far, spec.hover_thrust)


def torch_row(values):
    import torch

    return torch.as_tensor(np.asarray(values, dtype=np.float64)).view(1, 1, -1)


def test_bad_options_are_refused_with_config_errors():
    make = gymnasium.make
    for limit in (float("nan"), float("inf"), 0, -1, 0.001, "10", True):  # 0.001: under a 20 ms step
        with pytest.raises(ConfigError, match="time_limit must be a finite number of seconds"):
            make("mjlearn/CrazyflieHover-v0", time_limit=limit)
    with pytest.raises(ConfigError, match="observation_keys is empty: name at least one of state"):
        make("mjlearn/CrazyflieHover-v0", observation_keys=())
    with pytest.raises(ConfigError, match="must not repeat"):
        make("mjlearn/CrazyflieHover-v0", observation_keys=("state", "state"))
    assert make("mjlearn/CrazyflieHover-v0", observation_keys="gyro").observation_space.shape == (3,)
    with pytest.raises(
        UnknownNameError, match="unknown reward type 'sparse': expected one of dense, survival, tolerance"
    ):
        make("mjlearn/CrazyflieHoverNorm-v0", reward_type="sparse")


def test_a_bad_mujoco_gl_stops_only_rendering(tmp_path):
    script = (
        "import gymnasium, numpy as np, mjlearn.gym\n"
        "from mjlearn.errors import EnvironmentIOError\n"
        "env = gymnasium.make('mjlearn/CrazyflieRealHover-v0')\n"
        "env.reset(seed=0); env.step(env.unwrapped.robot.hover_thrust)\n"
        "try:\n"
        "    gymnasium.make('mjlearn/CrazyflieHover-v0', render_mode='rgb_array')\n"
        "except EnvironmentIOError as error:\n"
        "    print('refused:', error)\n"
    )
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    env.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "refused:" in done.stdout and "bogus" in done.stdout, done.stdout


def flight(name: str, steps: int, seed: int = 5):
    """(observations, true states, true gyro readings) of a PID flight of `steps` on id `name`."""
    env = gymnasium.make(name)
    unwrapped = env.unwrapped
    pid = PIDController(unwrapped.robot)
    pid.reset()
    observation, _ = env.reset(seed=seed)
    rows, truth, gyro = [observation], [unwrapped.true_state()], [unwrapped.dm_env.physics.gyro()]
    for _ in range(steps):
        observation, _, terminated, truncated, _ = env.step(pid.act({"state": observation[:12]}))
        rows.append(observation)
        truth.append(unwrapped.true_state())
        gyro.append(unwrapped.dm_env.physics.gyro())
        if terminated or truncated:
            break
    return np.array(rows), np.array(truth), np.array(gyro)


def lag_one_correlation(residuals: np.ndarray) -> float:
    """The lag-1 autocorrelation of (T, k) residual columns, pooled over the columns."""
    centred = residuals - residuals.mean(axis=0)
    return float((centred[1:] * centred[:-1]).sum() / (centred**2).sum())


def test_a_realistic_ids_observation_is_its_sensors_reading_and_an_ideal_ids_the_truth():
    rows, truth, gyro = flight("mjlearn/CrazyflieRealHover-v0", 120)
    assert len(rows) > 100  # the PID holds it that long on measured states from this start
    spec = load_robot("crazyflie_real")
    error = rows[:, :12] - truth
    n = error.shape[0] * 3  # samples per group of three axes
    # white noise of the configured std on position, velocity and rates (motion capture, the gyro):
    # the sample std is within 20% of it (its relative error is 1 / sqrt(2 n) ~ 4%: 5 sigma) and the
    # mean within 5 sigma / sqrt(n) of 0 (no bias: mocap, and the gyro calibrated at start-up)
    for columns, sigma in (
        (slice(0, 3), spec.param("mocap_position_noise")),
        (slice(3, 6), spec.param("mocap_velocity_noise")),
        (slice(9, 12), spec.param("gyro_noise")),
    ):
        group = error[:, columns]
        assert 0.8 * sigma < group.std() < 1.2 * sigma, (columns, group.std(), sigma)
        assert abs(group.mean()) < 5 * sigma / np.sqrt(n)
        assert abs(lag_one_correlation(group)) < 5 / np.sqrt(n)  # white: uncorrelated step to step
    # the attitude filter's error: correlated over tau = 25 steps, smaller than a raw reading's noise
    angles = error[:, 6:9]
    assert lag_one_correlation(angles) > 0.7 and 0 < angles.std() < 0.5 * spec.param("mocap_attitude_noise")
    imu = rows[:, 12:15] - gyro  # the IMU's gyro: a bias drawn for the episode, plus its noise
    sigma, bias = spec.param("gyro_noise"), spec.param("gyro_bias")
    assert 0.8 * sigma < (imu - imu.mean(axis=0)).std() < 1.2 * sigma
    assert np.all(np.abs(imu.mean(axis=0)) < 5 * bias)
    rows, truth, gyro = flight("mjlearn/CrazyflieHover-v0", 50)
    np.testing.assert_array_equal(rows[:, :12], truth)  # the ideal robot's sensors are exact
    np.testing.assert_array_equal(rows[:, 12:15], gyro)


def test_a_realistic_ids_action_first_acts_after_its_latency():
    lopsided = np.array([0.149, 0.0, 0.0, 0.149])
    for robot, latency in (("crazyflie_real", 1), ("crazyflie", 0)):
        assert load_robot(robot).control_latency == latency
        states = []
        for first in (load_robot(robot).hover_thrust, lopsided):
            env = gymnasium.make(mjgym.env_id(robot, "hover"))
            env.reset(seed=2)
            env.step(first)
            after_one = env.unwrapped.true_state()
            env.step(load_robot(robot).hover_thrust)
            states.append((after_one, env.unwrapped.true_state()))
        (hover_1, hover_2), (lop_1, lop_2) = states
        assert np.array_equal(hover_1, lop_1) == (latency == 1)  # the first decision had not acted yet
        assert not np.array_equal(hover_2, lop_2)
