"""The stable-baselines3 baselines: checkpoints of one run fly through `mjlearn run --controller sb3`;
MBPO's model rollouts are the learned-model env's transitions from real states; the survival reward
the learners train on ranks flights as the dense reward does; bad settings are refused before any
training. (A short SAC on the learned-model env beating a random policy:
tests/test_sb3_controller.py.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sb3 = pytest.importorskip(
    "stable_baselines3", reason='stable-baselines3 is not installed (pip install "mjlearn[rl]")'
)

from model_data import one_torch_thread  # noqa: E402, F401  (fixture)
from rounding import sum_rounding  # noqa: E402

from mjlearn.cli import main  # noqa: E402
from mjlearn.controllers.pid import PIDController  # noqa: E402
from mjlearn.controllers.sb3 import read_policy  # noqa: E402
from mjlearn.errors import ConfigError  # noqa: E402
from mjlearn.experiments.baselines import BaselineConfig, train_baseline  # noqa: E402
from mjlearn.experiments.collect import CollectConfig, collect  # noqa: E402
from mjlearn.gym import FlyerEnv  # noqa: E402
from mjlearn.gym.model_env import ModelEnv, predict  # noqa: E402
from mjlearn.gym.rewards import DenseReward  # noqa: E402
from mjlearn.gym.spaces import rl_observation  # noqa: E402
from mjlearn.models import make_model  # noqa: E402
from mjlearn.policies.sb3_baselines import branch, make_agent  # noqa: E402

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "baselines.py"


@pytest.fixture(scope="module")
def fitted(one_torch_thread):  # noqa: F811
    """(the exploration data, a lstsq model fitted on it)."""
    data = collect(
        CollectConfig(robot="crazyflie", controller="pid-noise", episodes=4, steps=100, obs="full")
    )[0]
    model = make_model("lstsq", "crazyflie", data.variables)
    model.fit(data)
    return data, model


def small_sac(env, seed: int = 0):
    return make_agent(
        "mbpo", env, seed, learning_starts=0, batch_size=64, policy_kwargs={"net_arch": [64, 64]}
    )


def test_model_rollouts_are_the_model_envs_transitions_from_real_states(fitted):
    data, model = fitted
    env = ModelEnv(model, normalize_actions=True)
    agent = small_sac(env)
    starts = data.observations[:: len(data.observations) // 16][:16]
    stored = branch(agent, model, starts, 3, np.random.default_rng(0))
    buffer = agent.replay_buffer
    assert stored == buffer.pos and 16 <= stored <= 48
    first = slice(0, 16)  # the first step of every branch, from the real states themselves
    np.testing.assert_array_equal(buffer.observations[first, 0], rl_observation(starts, env._bounds))
    thrusts = env._scale.thrust(buffer.actions[first, 0].astype(np.float64))
    expected = predict(model, starts, model_thrusts(env, thrusts), [None] * 16)
    np.testing.assert_array_equal(buffer.next_observations[first, 0], rl_observation(expected, env._bounds))
    assert np.all(buffer.rewards[:stored] <= 1)  # the survival form: 1 - cost / crash cost


def model_thrusts(env: ModelEnv, thrusts: np.ndarray) -> np.ndarray:
    return np.stack([env.robot.clip(u) for u in thrusts])


def test_start_from_begins_an_episode_at_a_given_state(fitted):
    data, model = fitted
    env = ModelEnv(model, normalize_actions=True)
    env.reset(seed=0)
    state = data.observations[7]
    np.testing.assert_array_equal(env.start_from(state), rl_observation(state, env._bounds))
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["time"] == env.robot.control_dt
    np.testing.assert_array_equal(
        env._state, predict(model, state[None], env.robot.hover_thrust[None], [None])[0]
    )
    with pytest.raises(ConfigError, match="12 finite"):
        env.start_from(np.full(12, np.nan))


def test_checkpoints_of_one_run_fly_through_run(tmp_path, one_torch_thread):  # noqa: F811
    config = BaselineConfig("ppo", seed=0, budgets=(128, 64))
    record = train_baseline(config, tmp_path, say=lambda text: None)
    assert [c["budget"] for c in record["checkpoints"]] == [64, 128]
    assert json.loads((tmp_path / "ppo_seed0.json").read_text()) == record
    for budget in (64, 128):
        assert not read_policy(config.policy_path(tmp_path, budget)).squashed  # PPO: clipped
    policy = str(tmp_path / "ppo_128_seed{seed}.zip")
    args = ["run", "--robot", "crazyflie", "--model", "oracle", "--controller", "sb3", "--sb3-policy", policy]
    args += [
        "--seed",
        "0",
        "--eval-episodes",
        "1",
        "--seconds",
        "0.5",
        "--no-video",
        "--out",
        str(tmp_path / "r"),
    ]
    assert main(args) in (0, 1)
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["controller"] == "sb3" and np.isfinite(metrics["pos_rms_m"])


def flight_returns(reward_type: str, pid: bool, seed: int = 1) -> tuple[float, int, float]:
    """(return, steps, crash cost) of one 50-step flight of a fresh PID (`pid`) or of full thrust on
    one side."""
    env = FlyerEnv("crazyflie", "hover", reward_type=reward_type, observation_keys=("state",), time_limit=1.0)
    pilot = PIDController(env.robot) if pid else None
    observation, _ = env.reset(seed=seed)
    total, steps, done = 0.0, 0, False
    while not done:
        thrust = pilot.act({"state": observation}) if pilot else np.array([0.149, 0, 0, 0.149])
        observation, reward, terminated, truncated, _ = env.step(thrust)
        assert reward <= 1.0
        total, steps, done = total + reward, steps + 1, terminated or truncated
    return total, steps, env._dense.crash_cost


def test_the_survival_reward_ranks_flights_as_the_dense_reward():
    """Survival return x crash cost - N x crash cost is the dense return of the same flight (N = 50
    steps to the limit), for a flight held to the limit and one that tips over within it."""
    robot = FlyerEnv("crazyflie", "hover").robot
    lengths = []
    for pid in (True, False):
        survival, steps, crash = flight_returns("survival", pid)
        dense, same_steps, _ = flight_returns("dense", pid)
        assert steps == same_steps
        lengths.append(steps)
        # the dense return's terms add up to about 50 x crash cost: its rounding bounds the difference
        assert survival * crash - 50 * crash == pytest.approx(
            dense, rel=0, abs=sum_rounding(100 * crash, 100)
        )
    assert lengths[0] == 50 and lengths[1] < 50  # one flown to the limit, one crashed
    with pytest.raises(ConfigError, match="no crash cost, so no survival reward"):
        DenseReward(robot, "fly-out", np.array([0.0, 0.0, 1.0]), survival=True)


def test_bad_settings_are_refused_before_any_training(tmp_path):
    for kwargs, match in (
        ({"algorithm": "td3"}, "one of sac, ppo, mbpo"),
        ({"algorithm": "sac", "budgets": (0,)}, "budgets"),
        ({"algorithm": "mbpo", "refit_every": 0}, "refit_every"),
        ({"algorithm": "sac", "reward": "tolerance"}, "one of survival, dense"),
    ):
        with pytest.raises(ConfigError, match=match):
            BaselineConfig(**kwargs)
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--algorithm", "sac", "--robot", "nope", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "nope" in result.stderr and not any(tmp_path.iterdir())
