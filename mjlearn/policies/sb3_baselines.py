"""stable-baselines3 learners for the model-free and MBPO-style baselines (the `rl` extra).

Settings, from rl-baselines3-zoo (hyperparams/sac.yml and ppo.yml, the entries of comparable
continuous-control tasks), each saved with the policy in the zip's `data`:
- SAC: the zoo's `Pendulum-v1` entry (the low-dimensional continuous-control task nearest a hover:
  learning_rate 1e-3, everything else stable-baselines3's defaults, which are the zoo's MuJoCo
  entries (HalfCheetah-v4, ...): buffer 1e6, batch 256, tau 0.005, gamma 0.99, one gradient step a
  step, automatic entropy, two 256-unit ReLU layers), with learning_starts 1000 (the zoo's MuJoCo
  entries wait 10 000 steps of 1e6; 1000 keeps that share of a 100 000-step budget);
- PPO: the zoo's MuJoCo entries (HalfCheetah-v4, ...: stable-baselines3's defaults, which are the PPO
  paper's MuJoCo settings: n_steps 2048, batch 64, 10 epochs, lr 3e-4, gamma 0.99, GAE 0.95, clip 0.2,
  two 64-unit Tanh layers) with their `normalize: true` for the reward only (VecNormalize's reward
  scaling acts in training alone; observation statistics would be needed in flight, and the flown
  zip carries none). The zoo's own Pendulum-v1 PPO uses gSDE, which the flown actor does not rebuild.
- MBPO-style SAC: the SAC above trained on model rollouts only (mbrl-lib's MBPO: real_data_ratio 0),
  `updates_per_step` gradient steps per real step (mbrl-lib: 20-40; fewer here, CPU-bound).

Every learner trains on TRAINING_REWARD, the survival form of the dense reward (`mjlearn.gym.rewards`:
the same objective, 1 - cost / crash cost a step flown). The dense form pays a crash in one step, for
every step left, the larger of the crash cost and the crash's own cost (up to 7000 on the Crazyflie,
more for a spinning crash, against 0.01-0.3 a step flown, and depending on the time left, which the
observation does not hold): SAC on it learnt to crash at low rates, its return rising from -20 000 to
-7700 while its episodes shortened from 88 to 37 steps (steps 2000-3000 against 3000-4000 of one run),
where on the survival form they grew to 100 steps and stayed there (docs/sample-efficiency.md).

`branch` is MBPO's model rollout: from states of the real data, `length` steps of the current
stochastic policy on the learned model (`ModelVectorEnv`, the task's dense reward and termination),
each step stored in the agent's replay buffer.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from mjlearn.errors import ConfigError
from mjlearn.gym.model_env import ModelVectorEnv

SAC_SETTINGS: dict = {"learning_rate": 1e-3, "learning_starts": 1000}  # zoo Pendulum-v1 (see above)
PPO_SETTINGS: dict = {}  # zoo MuJoCo entries: stable-baselines3's defaults (see above)
ALGORITHMS = ("sac", "ppo", "mbpo")
TRAINING_REWARD = "survival"  # the reward_type the learners train on (see above)


def make_agent(algorithm: str, env, seed: int, **overrides):
    """A stable-baselines3 SAC or PPO (`mbpo`: SAC) on `env` with the settings above, on the CPU."""
    import stable_baselines3 as sb3

    if algorithm not in ALGORITHMS:
        raise ConfigError(f"baseline algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    if algorithm == "ppo":
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        single = env
        env = VecNormalize(DummyVecEnv([lambda: Monitor(single)]), norm_obs=False, norm_reward=True)
        return sb3.PPO("MlpPolicy", env, seed=seed, device="cpu", **{**PPO_SETTINGS, **overrides})
    return sb3.SAC("MlpPolicy", env, seed=seed, device="cpu", **{**SAC_SETTINGS, **overrides})


def checkpoint_callback(budgets: Sequence[int], save: Callable[[object, int], None]):
    """A stable-baselines3 callback that calls save(agent, budget) as the agent's step count reaches
    each of `budgets` (ascending): one training run gives the policies of several budgets."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        def __init__(self):
            super().__init__()
            self.pending = sorted(int(b) for b in budgets)

        def _on_step(self) -> bool:
            while self.pending and self.num_timesteps >= self.pending[0]:
                save(self.model, self.pending.pop(0))
            return True

    return Checkpoints()


def branch(
    agent,
    model,
    starts: np.ndarray,
    length: int,
    rng: np.random.Generator,
    reward_type: str = TRAINING_REWARD,
) -> int:
    """MBPO's model rollouts: `length` steps of `agent`'s stochastic policy on `model` from each row of
    `starts` ((B, 12) real states), rewarded by `reward_type`, stored in `agent.replay_buffer`; a row
    stops where its episode ends. Returns the transitions stored."""
    env = ModelVectorEnv(model, len(starts), normalize_actions=True, reward_type=reward_type)
    observations, _ = env.reset(seed=int(rng.integers(2**31)))
    observations = env.start_from(starts)
    alive, stored = np.ones(len(starts), bool), 0
    for _ in range(length):
        actions, _ = agent.predict(observations, deterministic=False)
        after, rewards, terminated, truncated, _ = env.step(actions)
        for i in np.flatnonzero(alive):
            agent.replay_buffer.add(
                observations[i : i + 1],
                after[i : i + 1],
                actions[i : i + 1],
                rewards[i : i + 1],
                terminated[i : i + 1],
                [{"TimeLimit.truncated": bool(truncated[i])}],
            )
        stored += int(alive.sum())
        alive &= ~(terminated | truncated)
        observations = after
        if not alive.any():
            break
    return stored


def prepare_offline(agent) -> None:
    """Make `agent.train` callable outside `learn` (MBPO trains on a buffer it fills itself)."""
    from stable_baselines3.common.logger import configure

    agent.set_logger(configure(None, []))  # records nothing
    agent._current_progress_remaining = 1.0


__all__ = [
    "ALGORITHMS",
    "PPO_SETTINGS",
    "SAC_SETTINGS",
    "TRAINING_REWARD",
    "branch",
    "checkpoint_callback",
    "make_agent",
    "prepare_offline",
]
