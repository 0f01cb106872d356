"""Model-free and MBPO-style baselines trained with stable-baselines3, saved as policy files that
`--controller sb3 --sb3-policy FILE` flies in run, study and compare (scripts/baselines.py).

One training run per seed writes the policy at several budgets of real-environment transitions
(`{algorithm}_{budget}_seed{seed}.zip`) and `{algorithm}_seed{seed}.json`: for each checkpoint the real
transitions it had used and the wall time it took, so a sample-efficiency curve evaluates checkpoints
of one run rather than separate runs.
- `sac`, `ppo`: model-free, on the true task (`mjlearn/<Robot><Task>Norm-v0` observing the 12-state,
  `reward`: the survival form of the dense reward by default, `mjlearn.policies.sb3_baselines`); every
  environment step is a real transition.
- `mbpo`: SAC on the learned model (mbrl-lib's MBPO loop): the run's own exploration (the data the
  MPC of `mjlearn run` gets, same seed) and the run's model fit, then rounds of: model rollouts of
  `rollout_length` steps from `rollouts_per_step` x `refit_every` real states into SAC's buffer,
  `updates_per_step` x `refit_every` SAC updates, real flights of the current (deterministic, as
  mbrl-lib's `agent.act` by default) policy from the run's training starts until `refit_every`
  more real steps are in the data, and a refit on all of it. Real transitions: exploration plus flights.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjlearn.core.fileio import make_dir
from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import fly
from mjlearn.experiments.run import _explore, _fit
from mjlearn.experiments.seeds import run_seeds
from mjlearn.policies.sb3_baselines import (
    ALGORITHMS,
    TRAINING_REWARD,
    branch,
    checkpoint_callback,
    make_agent,
    prepare_offline,
)

LEARNER_REWARDS = ("survival", "dense")  # the reward types a baseline can train on (not tolerance)
TRAINING_STREAM = 3  # SeedSequence key of a model-free learner's environment (apart from a run's streams)


@dataclass(frozen=True)
class BaselineConfig:
    """One baseline training run (see the module docstring)."""

    algorithm: str
    robot: str = "crazyflie"
    task: str = "hover"
    seed: int = 0
    budgets: tuple[int, ...] = (5000, 10000, 20000)  # real transitions at which a policy is saved
    refit_every: int = 500  # mbpo: real steps between refits
    rollout_length: int = 1  # mbpo: model steps a branch
    rollouts_per_step: int = 20  # mbpo: branches per real step (mbrl-lib: 400)
    updates_per_step: int = 10  # mbpo: SAC updates per real step (mbrl-lib: 20-40)
    reward: str = TRAINING_REWARD  # the learner's reward_type (mjlearn.gym.rewards): survival or dense

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(
                f"baseline algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}"
            )
        if not self.budgets or any(not isinstance(b, int) or b < 1 for b in self.budgets):
            raise ConfigError(f"budgets must be whole numbers >= 1, got {list(self.budgets)}")
        object.__setattr__(self, "budgets", tuple(sorted(set(self.budgets))))
        if self.reward not in LEARNER_REWARDS:
            raise ConfigError(
                f"a learner's reward must be one of {', '.join(LEARNER_REWARDS)}, got {self.reward!r}"
            )
        for name in ("refit_every", "rollout_length", "rollouts_per_step", "updates_per_step"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {getattr(self, name)!r}")

    def policy_path(self, out: Path, budget: int) -> Path:
        return Path(out) / f"{self.algorithm}_{budget}_seed{self.seed}.zip"

    def run_config(self) -> RunConfig:
        """The `mjlearn run` of this robot, task and seed (its exploration, model and training starts)."""
        return RunConfig(robot=self.robot, task=self.task, seed=self.seed, video=False).resolve()


def train_baseline(config: BaselineConfig, out: Path, say: Callable[[str], None] = print) -> dict:
    """Train one baseline and save its checkpoints in `out`; returns (and writes) their record.

    Raises ConfigError for a robot, task or budget the learner cannot use.
    """
    out = Path(out)
    make_dir(out)
    torch.manual_seed(config.seed)
    torch.set_num_threads(1)  # one thread: the networks are small, and cores are shared
    trainer = _train_mbpo if config.algorithm == "mbpo" else _train_model_free
    record = {"config": {**config.__dict__, "budgets": list(config.budgets)}, "checkpoints": []}
    started = time.perf_counter()

    def save(agent, budget: int, transitions: int) -> None:
        agent.save(config.policy_path(out, budget))
        record["checkpoints"].append(
            {"budget": budget, "transitions": transitions, "wall_s": time.perf_counter() - started}
        )
        say(f"{config.algorithm} seed {config.seed}: saved at {transitions} real transitions")

    trainer(config, out, save, say)
    (out / f"{config.algorithm}_seed{config.seed}.json").write_text(json.dumps(record, indent=1))
    return record


def _train_model_free(config: BaselineConfig, out: Path, save, say) -> None:
    import gymnasium

    import mjlearn.gym  # noqa: F401  (registers the ids)
    from mjlearn.gym import env_id

    env = gymnasium.make(
        env_id(config.robot, config.task, normalized=True),
        observation_keys=("state",),
        reward_type=config.reward,
    )
    env.reset(seed=int(np.random.SeedSequence([config.seed, TRAINING_STREAM]).generate_state(1)[0]))
    agent = make_agent(config.algorithm, env, config.seed)
    callback = checkpoint_callback(config.budgets, lambda model, budget: save(model, budget, budget))
    agent.learn(total_timesteps=config.budgets[-1], callback=callback)


def _train_mbpo(config: BaselineConfig, out: Path, save, say) -> None:
    from mjlearn.gym.model_env import ModelEnv

    run = config.run_config()
    device = torch.device("cpu")
    data = _explore(run, out, False, say)
    model, _ = _fit(run, data, device, False)
    env = ModelEnv(model, config.task, normalize_actions=True, reward_type=config.reward)
    agent = make_agent("mbpo", env, config.seed, learning_starts=0)
    prepare_offline(agent)
    rng = np.random.default_rng(config.seed)
    starts = iter(run_seeds(run.seed, run.explore_episodes, config.budgets[-1], run.eval_episodes).training)
    flying = dataclasses.replace(
        run, controller="sb3", model="oracle", model_options=(), sb3_policy=str(out / "current.zip")
    )
    pending = list(config.budgets)
    while pending:
        rows = data.observations[
            rng.integers(len(data.observations), size=config.rollouts_per_step * config.refit_every)
        ]
        branch(agent, model, rows, config.rollout_length, rng, config.reward)
        agent.train(gradient_steps=config.updates_per_step * config.refit_every, batch_size=agent.batch_size)
        while pending and data.n_transitions >= pending[0]:
            save(agent, pending.pop(0), data.n_transitions)
        if not pending:
            break
        agent.save(out / "current.zip")
        gathered = 0
        while gathered < config.refit_every:
            (flight,) = fly(flying, run.robot_spec(), None, device, [next(starts)], video=False)
            joined = flight.dataset.with_channels(data.meta.channels)  # a track flight's reference dropped
            data, gathered = data.concatenate(joined), gathered + joined.n_transitions
        say(f"mbpo seed {config.seed}: {data.n_transitions} real transitions, refitting")
        model, _ = _fit(run, data, device, False)
    (out / "current.zip").unlink(missing_ok=True)


__all__ = ["BaselineConfig", "train_baseline"]
