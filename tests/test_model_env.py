"""The learned-model gymnasium env (mjlearn.gym.model_env): the model's transitions, the task's start,
reward and termination, the MuJoCo id's spaces, the vector variant row for row, and check_env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")  # the gym extra

from gymnasium.utils.env_checker import check_env  # noqa: E402
from model_data import one_torch_thread  # noqa: E402, F401  (fixture)
from rounding import EPS  # noqa: E402

import mjlearn.gym as mjgym  # noqa: E402
from mjlearn.errors import ConfigError, UnknownNameError  # noqa: E402
from mjlearn.experiments.collect import CollectConfig, collect  # noqa: E402
from mjlearn.gym.model_env import ModelEnv, ModelVectorEnv, predict  # noqa: E402
from mjlearn.gym.rewards import DenseReward  # noqa: E402
from mjlearn.models import make_model  # noqa: E402
from mjlearn.robots import load_robot  # noqa: E402
from mjlearn.robots.state import STATE_NAMES  # noqa: E402
from mjlearn.suite.flyer import termination_codes  # noqa: E402

UNBOUNDED = "observation space m"  # velocities and rates have no physical bound (as on the MuJoCo ids)
EPS32 = np.finfo(np.float32).eps


@pytest.fixture(scope="module")
def data():
    return collect(
        CollectConfig(robot="crazyflie", controller="pid-noise", episodes=4, steps=100, obs="full")
    )[0]


@pytest.fixture(scope="module")
def models(data, one_torch_thread):  # noqa: F811
    fitted = {}
    for name, options in {"lstsq": {}, "mlp": {"epochs": 3}, "ensemble": {"epochs": 3, "members": 3}}.items():
        fitted[name] = make_model(name, "crazyflie", data.variables, **options)
        fitted[name].fit(data)
    return fitted


def fly(env, seed: int, steps: int, rng_seed: int = 0):
    """(states, thrusts, next states, rewards, infos) of random normalised actions from reset(seed)."""
    rng = np.random.default_rng(rng_seed)
    env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        state = env.unwrapped._state.copy()
        action = rng.uniform(-0.3, 0.3, 4).astype(env.action_space.dtype)
        thrust = env.unwrapped._scale.thrust(action) if env.unwrapped.normalized else action
        _, reward, terminated, truncated, info = env.step(action)
        rows.append((state, thrust, env.unwrapped._state.copy(), reward, info))
        if terminated or truncated:
            break
    return [np.array([row[k] for row in rows]) for k in range(4)] + [[row[4] for row in rows]]


def test_transitions_equal_the_models_predict(models):
    for name, model in models.items():
        env = ModelEnv(model, normalize_actions=True)
        states, thrusts, after, _, infos = fly(env, seed=3, steps=40)
        members = [infos[0]["member"]] * len(states) if model.n_members > 1 else [None] * len(states)
        assert {info["member"] for info in infos} == {members[0] if members[0] is not None else -1}
        if name == "lstsq":  # float64 closed form, row by row as the env calls it: the same bits
            rows = [predict(model, s[None], u[None], [None])[0] for s, u in zip(states, thrusts)]
            np.testing.assert_array_equal(after, np.array(rows))
        else:  # float32 networks, every row in one call: the change agrees to a few float32 roundings of its size per column
            expected = predict(model, states, thrusts, members)
            scale = np.abs(expected - states).max(axis=0) + np.finfo(np.float64).tiny
            np.testing.assert_allclose(
                after - states, expected - states, rtol=0, atol=64 * EPS32 * scale.max()
            )
            assert np.all(np.abs((after - states) - (expected - states)) <= 64 * EPS32 * scale)


def test_an_ensemble_draws_its_member_per_episode_from_the_seed(models):
    env = ModelEnv(models["ensemble"])
    drawn = [env.reset(seed=seed)[1]["member"] for seed in range(12)]
    assert set(drawn) == {0, 1, 2}  # 12 draws of 3: all appear
    assert drawn == [ModelEnv(models["ensemble"]).reset(seed=seed)[1]["member"] for seed in range(12)]


@pytest.mark.parametrize("normalized", [False, True])
def test_spaces_and_start_are_the_mujoco_ids(models, normalized):
    mujoco = gymnasium.make(mjgym.env_id("crazyflie", "hover", normalized), observation_keys=("state",))
    env = ModelEnv(models["lstsq"], normalize_actions=normalized)
    assert env.observation_space == mujoco.observation_space and env.action_space == mujoco.action_space
    eps = np.finfo(env.observation_space.dtype).eps  # MuJoCo's round trip through qpos: last bits

    def same(ours, theirs):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=4 * eps * np.abs(theirs).max())

    for seed in (0, 7):
        same(env.reset(seed=seed)[0], mujoco.reset(seed=seed)[0])
        same(env.reset()[0], mujoco.reset()[0])  # the stream continues alike


def test_rewards_are_the_tasks_and_endings_its_termination(models):
    env = ModelEnv(models["lstsq"], reward_type="tolerance")
    mujoco = mjgym.FlyerEnv("crazyflie", "hover")
    states, _, after, rewards, infos = fly(env, seed=1, steps=30)
    for state, reward in zip(after, rewards):
        mujoco.dm_env.physics.set_state12(state)
        # MuJoCo holds the attitude as a quaternion: the Euler round trip rounds each angle by a few
        # eps, and the reward's slope (~1 / its margin, 1e2 on the Crazyflie) carries that through
        expected = mujoco.dm_env.task.get_reward(mujoco.dm_env.physics)
        assert reward == pytest.approx(expected, rel=0, abs=1e4 * EPS)
    dense = ModelEnv(models["lstsq"], normalize_actions=True)
    env.reset(seed=2)
    dense.reset(seed=2)
    objective, steps = DenseReward(dense.robot, "hover", dense.task.target), 0
    while True:  # full thrust on one side: it tips over
        thrust = dense._scale.thrust(np.array([1, 1, -1, -1], np.float32))
        _, reward, terminated, truncated, info = dense.step(np.array([1, 1, -1, -1], np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated
    code = int(termination_codes(dense._state, dense.robot, dense.task.target))
    assert info["end_reason"] == ("physics_divergence", "tilt", "left_box")[code - 1]
    cost = objective.cost(dense._state, thrust)
    crash = objective.crash_cost
    assert reward == pytest.approx(-(cost + (dense._max_steps - steps) * max(cost, crash)), rel=1e-12)
    with pytest.raises(gymnasium.error.ResetNeeded):
        dense.step(np.zeros(4, np.float32))


def test_a_short_episode_is_truncated_at_the_time_limit(models):
    env = ModelEnv(models["lstsq"], time_limit=0.1)
    env.reset(seed=0)
    ends = [env.step(env.robot.hover_thrust)[3] for _ in range(round(0.1 / env.robot.control_dt))]
    assert ends[-1] and not any(ends[:-1])


def test_the_vector_envs_rows_are_the_single_envs(models):
    for model in (models["lstsq"], models["ensemble"]):
        vector = ModelVectorEnv(model, 3, normalize_actions=True, time_limit=0.4)
        singles = [ModelEnv(model, normalize_actions=True, time_limit=0.4) for _ in range(3)]
        observations, infos = vector.reset(seed=10)
        expected = [env.reset(seed=10 + i) for i, env in enumerate(singles)]
        np.testing.assert_array_equal(observations, np.stack([row[0] for row in expected]))
        assert list(infos["member"]) == [row[1]["member"] for row in expected]
        rng = np.random.default_rng(0)
        ended = np.zeros(3, bool)
        for _ in range(45):  # past the 20-step limit: the rows autoreset on the next step
            actions = rng.uniform(-0.5, 0.5, (3, 4)).astype(np.float32)
            observation, reward, terminated, truncated, _ = vector.step(actions)
            for i, env in enumerate(singles):
                row = (*env.reset(), 0.0, False, False) if ended[i] else env.step(actions[i])
                single_observation, single_reward = row[0], row[1] if not ended[i] else 0.0
                np.testing.assert_allclose(observation[i], single_observation, rtol=0, atol=4 * EPS32)
                assert reward[i] == pytest.approx(single_reward, rel=1e-9, abs=1e-12)
            ended = terminated | truncated


def test_check_env_passes_with_no_warning_but_the_unbounded_rates(models):
    pytest.importorskip(
        "stable_baselines3", reason='stable-baselines3 is not installed (pip install "mjlearn[rl]")'
    )
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for name in ("lstsq", "ensemble"):
        for normalized in (False, True):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                check_env(ModelEnv(models[name], normalize_actions=normalized), skip_render_check=True)
            assert not [str(w.message) for w in caught if UNBOUNDED not in str(w.message)]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sb3_check_env(ModelEnv(models[name], normalize_actions=True))


def test_the_registered_ids_and_make_vec_read_a_model_file(models, tmp_path):
    path = models["mlp"].save(tmp_path / "model.pt")
    env = mjgym.make("mjlearn/LearnedModelNorm-v0", model=str(path), task="fly-out")
    assert env.unwrapped.normalized and env.unwrapped.task.__class__.__name__ == "FlyOut"
    vector = gymnasium.make_vec(
        "mjlearn/LearnedModel-v0", num_envs=2, vectorization_mode="vector_entry_point", model=str(path)
    )
    assert vector.reset(seed=0)[0].shape == (2, 12) and vector.action_space.shape == (2, 4)


def test_models_it_cannot_fly_are_refused(data, models):
    history = make_model("lstsq", "crazyflie", data.variables, history=2)
    history.fit(data)
    with pytest.raises(ConfigError, match="without history"):
        ModelEnv(history)
    with pytest.raises(ConfigError, match="fit the model"):
        ModelEnv(make_model("lstsq", "crazyflie", data.variables))
    with pytest.raises(UnknownNameError):
        ModelEnv(models["lstsq"], task="loop")
    with pytest.raises(ConfigError, match="num_envs"):
        ModelVectorEnv(models["lstsq"], 0)
    positions = collect(
        CollectConfig(robot="crazyflie", controller="pid-noise", episodes=2, steps=50, obs="x,y,z")
    )[0]
    other = make_model("lstsq", "crazyflie", positions.variables)
    other.fit(positions)
    with pytest.raises(ConfigError, match="12-state"):
        ModelEnv(other)


def test_no_crash_scores_better_than_staying_anywhere_in_the_box():
    """A tilt crash at the target once paid its own small cost for the steps left (a learner's best
    move was to tip over at once); now it pays at least the costliest place the robot could stay."""
    for name in ("crazyflie", "ionocraft"):
        robot = load_robot(name)
        reward = DenseReward(robot, "hover", robot.hover_position)
        tipped = np.array(robot.hover_state, dtype=np.float64)
        tipped[STATE_NAMES.index("roll")] = robot.param("tilt_limit")
        box = np.asarray(robot.params["flight_box"], np.float64)
        rng = np.random.default_rng(0)
        for _ in range(50):  # level, at rest, anywhere in the box, any thrust in range
            state = np.array(robot.hover_state, dtype=np.float64)
            state[0:3] += rng.uniform(-1.0, 1.0, 3) * box
            thrust = rng.uniform(robot.ctrl_low, robot.ctrl_high)
            assert reward(tipped, robot.hover_thrust, steps_left=100) < 101 * reward(state, thrust)
