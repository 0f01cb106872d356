"""The real clients: what mjlearn writes and registers works in the libraries it serves, run by them.

mbrl-lib 0.2.0 loads `mjlearn export --format mbrl`, iterates it, trains its ensemble on it and plans
with PETS on a gymnasium id; stable-baselines3's `check_env` passes without a warning on every
normalised id, and PPO and SAC learn on one. The `clients` extra (`pip install -e ".[clients]"`, then
`pip install --no-deps mbrl==0.2.0`: its pins would replace gymnasium 1.x; scripts/setup.sh does both);
each test is skipped, saying so, without it. gymnasium's own `check_env` runs in tests/test_gym.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mjlearn.cli import main
from mjlearn.data.export import mbrl_arrays
from mjlearn.experiments.collect import CollectConfig, collect

EXTRA = (
    'the clients extra: pip install -e ".[clients]" && pip install --no-deps mbrl==0.2.0 (scripts/setup.sh)'
)


def needs(module: str):
    """The client library `module`, or a skip that says how to install it."""
    return pytest.importorskip(module, reason=f"{module} is not installed ({EXTRA})")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(folder holding replay_buffer.npz, the dataset): Crazyflie episodes that the task ended (random
    thrusts tip it over) and that the collection's length cut (a noisy PID holds it)."""
    needs("mbrl")
    tipping, _ = collect(
        CollectConfig(robot="crazyflie", controller="random", sigma=0.02, episodes=3, steps=60)
    )
    held, _ = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=60))
    dataset = tipping.concatenate(held)
    folder = tmp_path_factory.mktemp("rb")
    data = dataset.save(folder / "data.npz")
    assert main(["export", "--format", "mbrl", str(data), "--out", str(folder / "replay_buffer.npz")]) == 0
    return folder, dataset


def loaded(folder, dataset):
    """mbrl-lib's ReplayBuffer, loaded from `folder` as mbrl-lib's own examples load one."""
    needs("mbrl")
    from mbrl.util.replay_buffer import ReplayBuffer

    buffer = ReplayBuffer(
        10_000,
        (len(dataset.variables),),
        (4,),
        rng=np.random.default_rng(0),
        max_trajectory_length=int(dataset.lengths.max()),
    )
    buffer.load(folder)
    return buffer


def test_mbrl_lib_loads_the_export_whole_with_its_episodes(exported):
    folder, dataset = exported
    buffer = loaded(folder, dataset)
    ours = mbrl_arrays(dataset)
    everything = buffer.get_all()
    assert len(buffer) == dataset.n_transitions
    np.testing.assert_array_equal(everything.obs, ours["obs"])
    np.testing.assert_array_equal(everything.act, ours["action"])
    np.testing.assert_array_equal(everything.next_obs, ours["next_obs"])
    np.testing.assert_array_equal(everything.terminateds, ours["terminated"])
    np.testing.assert_array_equal(everything.truncateds, ours["truncated"])
    assert everything.terminateds.any() and everything.truncateds.any()  # both kinds of episode end
    starts = np.cumsum(dataset.lengths) - dataset.lengths
    np.testing.assert_array_equal(buffer.trajectory_indices, np.stack([starts, starts + dataset.lengths], 1))
    episode = buffer.sample_trajectory()  # one whole episode, as mbrl-lib samples them
    assert len(episode) in dataset.lengths and (episode.terminateds[-1] or episode.truncateds[-1])
    np.testing.assert_array_equal(episode.next_obs[:-1], episode.obs[1:])


def test_mbrl_lib_0_2_refuses_the_0_1_layout_which_is_why_both_exist(exported, tmp_path):
    folder, dataset = exported
    needs("mbrl")
    from mbrl.util.replay_buffer import ReplayBuffer

    out = tmp_path / "replay_buffer.npz"
    assert main(["export", "--format", "mbrl-0.1", str(folder / "data.npz"), "--out", str(out)]) == 0
    with pytest.raises(KeyError, match="terminated is not a file in the archive"):
        ReplayBuffer(10_000, (len(dataset.variables),), (4,)).load(tmp_path)


def test_mbrl_lib_iterates_the_export_for_an_ensemble_and_trains_it_one_epoch(exported):
    folder, dataset = exported
    buffer = loaded(folder, dataset)
    torch = needs("torch")
    import mbrl.models
    import mbrl.util.common
    import omegaconf

    torch.manual_seed(0)
    train, validation = mbrl.util.common.get_basic_buffer_iterators(
        buffer, batch_size=32, val_ratio=0.2, ensemble_size=3, shuffle_each_epoch=True
    )
    batch = next(iter(train))
    assert batch.obs.shape[0] == 3 and batch.obs.shape[2] == len(dataset.variables)  # one row per member
    assert train.num_stored + validation.num_stored == dataset.n_transitions
    model = mbrl.util.common.create_one_dim_tr_model(ensemble_config(omegaconf), buffer.obs.shape[1:], (4,))
    model.update_normalizer(buffer.get_all())
    trainer = mbrl.models.ModelTrainer(model, optim_lr=1e-3)
    before = trainer.evaluate(validation)
    losses, scores = trainer.train(train, validation, num_epochs=1, silent=True)
    assert len(losses) == 1 and np.isfinite(losses[0]) and np.isfinite(scores[0])
    assert trainer.evaluate(validation).mean() < before.mean()  # it learned something of the dynamics


def ensemble_config(omegaconf):
    """mbrl-lib's GaussianMLP ensemble config (its examples' gaussian_mlp_ensemble.yaml, small), with
    `_recursive_: False`: hydra 1.3 would otherwise instantiate the activation's config itself and
    fail on it ("Object of unsupported type: 'SiLU'")."""
    return omegaconf.OmegaConf.create(
        {
            "dynamics_model": {
                "_target_": "mbrl.models.GaussianMLP",
                "_recursive_": False,
                "device": "cpu",
                "num_layers": 2,
                "ensemble_size": 3,
                "hid_size": 32,
                "deterministic": False,
                "propagation_method": "random_model",
                "activation_fn_cfg": {"_target_": "torch.nn.SiLU"},
            },
            "algorithm": {"learned_rewards": False, "target_is_delta": True, "normalize": True},
            "overrides": {},
        }
    )


def test_mbrl_lib_plans_with_pets_on_the_ensemble_and_flies_the_gym_id(exported):
    folder, dataset = exported
    buffer = loaded(folder, dataset)
    torch = needs("torch")
    gymnasium = needs("gymnasium")
    import mbrl.models
    import mbrl.planning
    import mbrl.util.common
    import omegaconf

    import mjlearn.gym  # noqa: F401  (registers the ids)
    from mjlearn.robots.state import STATE_NAMES
    from mjlearn.suite.flyer import termination_codes
    from mjlearn.suite.objectives import make_objective

    torch.manual_seed(0)
    model = mbrl.util.common.create_one_dim_tr_model(ensemble_config(omegaconf), (12,), (4,))
    model.update_normalizer(buffer.get_all())
    env = gymnasium.make("mjlearn/CrazyflieHover-v0", observation_keys=("state",))  # what the data hold
    robot, target = env.unwrapped.robot, env.unwrapped.dm_env.task.target
    objective = make_objective("hover", robot, STATE_NAMES, target=target)

    def ended(action, next_obs):
        return torch.as_tensor(termination_codes(next_obs.numpy(), robot, target) != 0).view(-1, 1)

    def reward(action, next_obs):
        return -objective.per_step(next_obs[:, None], action[:, None]).float().view(-1, 1)

    model_env = mbrl.models.ModelEnv(env, model, ended, reward, generator=torch.Generator().manual_seed(0))
    agent = mbrl.planning.create_trajectory_optim_agent_for_model(model_env, pets_config(env, omegaconf), 3)
    observation, _ = env.reset(seed=0)
    agent.reset()
    for _ in range(3):
        action = agent.act(observation)
        assert action.shape == (4,) and np.all(np.isfinite(action)) and action in env.action_space
        observation, *_ = env.step(action)


def pets_config(env, omegaconf):
    """mbrl-lib's TrajectoryOptimizerAgent with CEM (its pets.yaml and cem config, small), with
    `_recursive_: False`, without which hydra 1.3 asks for the optimizer's bounds before the agent
    fills them in (MissingMandatoryValue: optimizer_cfg.lower_bound)."""
    return omegaconf.OmegaConf.create(
        {
            "_target_": "mbrl.planning.TrajectoryOptimizerAgent",
            "_recursive_": False,
            "action_lb": env.action_space.low.tolist(),
            "action_ub": env.action_space.high.tolist(),
            "planning_horizon": 5,
            "replan_freq": 1,
            "verbose": False,
            "optimizer_cfg": {
                "_target_": "mbrl.planning.CEMOptimizer",
                "num_iterations": 2,
                "elite_ratio": 0.1,
                "population_size": 30,  # a multiple of the ensemble's 3 members
                "alpha": 0.1,
                "device": "cpu",
                "lower_bound": "???",
                "upper_bound": "???",
                "return_mean_elites": True,
                "clipped_normal": False,
            },
        }
    )


def normalised_ids():
    gymnasium = pytest.importorskip("gymnasium", reason='the gym extra: pip install -e ".[gym]"')
    import mjlearn.gym

    return gymnasium, sorted(mjlearn.gym.NORMALIZED_IDS)


def test_stable_baselines3_check_env_passes_without_a_warning_on_every_normalised_id():
    needs("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    gymnasium, names = normalised_ids()
    for name in names:
        env = gymnasium.make(name)  # through gymnasium's own wrappers and passive checker too
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env)
        env.close()


@pytest.fixture
def one_torch_thread():
    """One torch thread: a few hundred updates of small nets run faster alone than split over cores
    that the other tests' processes share."""
    torch = needs("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("algorithm", ["PPO", "SAC"])
def test_stable_baselines3_learns_on_a_normalised_id_and_acts_finitely(algorithm, one_torch_thread):
    sb3 = needs("stable_baselines3")
    gymnasium, _ = normalised_ids()
    env = gymnasium.make("mjlearn/CrazyflieHoverNorm-v0", time_limit=2.0)
    options = {
        "PPO": {"n_steps": 128, "batch_size": 64, "n_epochs": 2},
        "SAC": {"learning_starts": 100, "buffer_size": 1000, "batch_size": 64},  # 150 updates
    }[algorithm]
    small = {"net_arch": [64, 64]}  # a few hundred steps: the default 256 x 256 nets only take longer
    agent = getattr(sb3, algorithm)("MlpPolicy", env, seed=0, device="cpu", policy_kwargs=small, **options)
    agent.learn(total_timesteps=256 if algorithm == "PPO" else 250)
    assert agent.num_timesteps >= 250
    observation, _ = env.reset(seed=1)
    for _ in range(20):
        action, _ = agent.predict(observation, deterministic=True)
        assert action.dtype == np.float32 and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)
        observation, reward, terminated, truncated, _ = env.step(action)
        assert np.isfinite(reward)
        if terminated or truncated:
            observation, _ = env.reset()
