"""`--controller sb3`: a short seeded SAC on the learned-model env beats a random policy, is saved, and
flies through `mjlearn rollout` on the sensors' 12-state; SAC and PPO files read without unpickling act
as stable-baselines3's own predict; files for another interface or actor are refused."""

from __future__ import annotations

import numpy as np
import pytest

sb3 = pytest.importorskip(
    "stable_baselines3", reason='stable-baselines3 is not installed (pip install "mjlearn[rl]")'
)

import torch  # noqa: E402
from model_data import one_torch_thread  # noqa: E402, F401  (fixture)
from rounding import EPS32, sum_rounding  # noqa: E402

from mjlearn.cli import main  # noqa: E402
from mjlearn.controllers.registry import make_controller  # noqa: E402
from mjlearn.controllers.sb3 import read_policy  # noqa: E402
from mjlearn.errors import PolicyFileError  # noqa: E402
from mjlearn.experiments.collect import CollectConfig, collect  # noqa: E402
from mjlearn.gym.model_env import ModelEnv  # noqa: E402
from mjlearn.models import make_model  # noqa: E402
from mjlearn.robots import load_robot  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory, one_torch_thread):  # noqa: F811
    """(SAC policy file, the model env, the agent, the random policy's mean return)."""
    data = collect(
        CollectConfig(robot="crazyflie", controller="pid-noise", episodes=4, steps=100, obs="full")
    )[0]
    model = make_model("lstsq", "crazyflie", data.variables)
    model.fit(data)
    env = ModelEnv(model, normalize_actions=True, time_limit=1.0)
    options = {
        "learning_starts": 100,
        "buffer_size": 2000,
        "batch_size": 64,
        "policy_kwargs": {"net_arch": [64, 64]},
    }
    agent = sb3.SAC("MlpPolicy", env, seed=0, device="cpu", **options)
    rng = np.random.default_rng(0)
    random_return = mean_return(env, lambda x: rng.uniform(-1, 1, 4).astype(np.float32))
    agent.learn(total_timesteps=400)
    path = tmp_path_factory.mktemp("sb3") / "sac.zip"
    agent.save(path)
    return path, env, agent, random_return


def mean_return(env, policy, seeds=range(100, 105)) -> float:
    totals = []
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        total, ended = 0.0, False
        while not ended:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            total, ended = total + reward, terminated or truncated
        totals.append(total)
    return float(np.mean(totals))


def test_a_short_sac_on_the_learned_model_beats_a_random_policy(trained):
    _, env, agent, random_return = trained
    learned = mean_return(env, lambda x: agent.predict(x, deterministic=True)[0])
    assert np.isfinite(learned) and learned > random_return


def test_the_controller_reads_the_sensors_estimate_and_maps_actions_as_the_norm_ids(trained):
    path, env, agent, _ = trained
    robot = load_robot("crazyflie")
    controller = make_controller("sb3", robot, path=path)
    estimate = env.reset(seed=3)[0].astype(np.float64)
    thrust = controller.act({"estimate": estimate, "measured": estimate, "pending_actions": np.zeros((0, 4))})
    action = agent.predict(estimate.astype(np.float32), deterministic=True)[0]
    tolerance = sum_rounding(env._scale.half_width, 256, EPS32)  # a 256-wide layer's float32 sums
    np.testing.assert_allclose(thrust, env._scale.thrust(action), rtol=0, atol=tolerance)


def norm_env():
    import gymnasium

    import mjlearn.gym  # noqa: F401  (registers the ids)

    return gymnasium.make("mjlearn/CrazyflieHoverNorm-v0", observation_keys=("state",), time_limit=0.5)


def observations(env, count: int = 64) -> np.ndarray:
    """Starts and random points of the observation box (velocities and rates up to 3 / 10), some
    outside the bounds the policy clips to: what the actors must agree on."""
    rng = np.random.default_rng(5)
    space = env.observation_space
    low = np.where(np.isfinite(space.low), space.low, -3.0)
    high = np.where(np.isfinite(space.high), space.high, 3.0)
    points = rng.uniform(low, high, size=(count, 12)) * rng.choice([1.0, 1.5], size=(count, 1))
    starts = [env.reset(seed=s)[0] for s in range(8)]
    return np.concatenate([points, starts]).astype(np.float32)


@pytest.mark.parametrize(
    "algorithm, options",
    [
        ("SAC", {"learning_starts": 50, "batch_size": 32, "policy_kwargs": {"net_arch": [32, 16]}}),
        ("PPO", {"n_steps": 64, "batch_size": 32, "n_epochs": 2, "policy_kwargs": {"net_arch": [16]}}),
        (
            "PPO",
            {
                "n_steps": 64,
                "batch_size": 32,
                "policy_kwargs": {"activation_fn": torch.nn.ReLU, "net_arch": {"pi": [24, 24], "vf": [8]}},
            },
        ),
    ],
)
def test_a_policy_read_without_pickle_acts_as_sb3_predicts(tmp_path, algorithm, options, one_torch_thread):  # noqa: F811
    env = norm_env()
    agent = getattr(sb3, algorithm)("MlpPolicy", env, seed=1, device="cpu", **options)
    agent.learn(total_timesteps=200)
    agent.save(tmp_path / "agent.zip")
    policy = read_policy(tmp_path / "agent.zip")
    assert policy.squashed == (algorithm == "SAC")
    tolerance = sum_rounding(1.0, 32, EPS32)  # |action| <= 1, the widest layer's float32 sums
    for x in observations(env):
        ours, theirs = policy.act(x), agent.predict(x, deterministic=True)[0]
        assert ours.dtype == np.float32 and ours.shape == (4,)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=tolerance)


def rewrite(source, target, data=None, state=None) -> None:
    """A copy of zip `source` with its `data` JSON or `policy.pth` bytes replaced."""
    import json
    import zipfile

    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for name in old.namelist():
            content = old.read(name)
            if name == "data" and data is not None:
                content = json.dumps(data(json.loads(content))).encode()
            if name == "policy.pth" and state is not None:
                content = state
            new.writestr(name, content)


def test_actors_not_rebuilt_here_are_refused(tmp_path, trained):
    import pickle

    env = norm_env()
    sb3.TD3("MlpPolicy", env, device="cpu", learning_starts=10).save(tmp_path / "td3.zip")
    sde = {"n_steps": 64, "batch_size": 32, "use_sde": True}
    sb3.PPO("MlpPolicy", env, device="cpu", **sde).save(tmp_path / "sde.zip")
    source = trained[0]

    def activation(data):
        data["policy_kwargs"]["activation_fn"] = "<class 'mymodule.Swish'>"
        return data

    rewrite(source, tmp_path / "swish.zip", data=activation)
    rewrite(
        source, tmp_path / "pickle.zip", state=pickle.dumps(np.array([1.0]).view(np.recarray), protocol=2)
    )
    for name, match in (
        ("td3.zip", "td3.policies policy"),
        ("sde.zip", "use_sde=True"),
        ("swish.zip", "activation"),
        ("pickle.zip", "not a stable-baselines3 policy file"),
    ):
        with pytest.raises(PolicyFileError, match=match):
            read_policy(tmp_path / name)


def test_the_saved_policy_flies_through_rollout(trained, capsys):
    path = trained[0]
    code = main(["rollout", "--controller", "sb3", "--policy", str(path), "--seconds", "1", "--seed", "2"])
    out = capsys.readouterr().out
    assert code in (0, 1) and "crazyflie hover with sb3" in out
    assert "nan" not in out and "inf " not in out


def test_policies_of_another_interface_are_refused(tmp_path, trained):
    import gymnasium

    import mjlearn.gym  # noqa: F401  (registers the ids)

    full = sb3.SAC(
        "MlpPolicy", gymnasium.make("mjlearn/CrazyflieHoverNorm-v0"), device="cpu", learning_starts=10
    )
    full.save(tmp_path / "full.zip")  # observes all 22 entries, not the 12-state
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    ionocraft = load_robot("ionocraft")
    for path, match in (
        (tmp_path / "full.zip", "12-state"),
        (tmp_path / "junk.zip", "not a stable-baselines3"),
    ):
        with pytest.raises(PolicyFileError, match=match):
            make_controller("sb3", load_robot("crazyflie"), path=path)
    with pytest.raises(PolicyFileError, match="flight box"):
        make_controller("sb3", ionocraft, path=trained[0])
    assert main(["rollout", "--controller", "sb3", "--policy", str(tmp_path / "junk.zip")]) == 3
