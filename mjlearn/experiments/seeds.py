"""A run's seed streams: the episodes it trains on and the flights it reports, disjoint by construction.

Every episode of a run draws its (task, controller, sensor) seeds from one `numpy.random.SeedSequence`
under the run's `seed` (`mjlearn.experiments.collect.stream_seeds`: the task seed fixes the initial state, the
sensor seed the noise and per-episode bias of the sensors, the controller seed an explorer's noise),
and each kind of episode has spawn keys of its own, so no two episodes share a SeedSequence:
- exploration episode i: (i,), as `mjlearn collect` draws it;
- the training flight of model-based RL round r (new starts every round): (TRAINING, r);
- evaluation flight j: (EVALUATION, j).
Distinct SeedSequences could still, with odds of about 2^-32 a pair, give equal 32-bit seeds; a
candidate training or evaluation episode sharing any seed with an episode before it is skipped, so
no evaluation flight shares its initial state's seed or its sensor stream with an episode the model
was trained on. The robot's control latency is a fixed number of steps (nothing is drawn for it);
a randomising robot's physics is one airframe per robot seed (`mjlearn.experiments.collect.airframe`), the same
robot in training and evaluation by design.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import episode_seeds, stream_seeds

TRAINING, EVALUATION = 1, 2  # spawn_key[0] of a run's training flights and evaluation flights

EpisodeSeeds = tuple[int, int, int]  # (task, controller, sensor)


@dataclass(frozen=True)
class RunSeeds:
    """The seeds of every episode of one run, in the order they are flown."""

    exploration: tuple[EpisodeSeeds, ...]  # the exploration episodes' (data.npz holds them first)
    training: tuple[EpisodeSeeds, ...]  # one training flight per model-based RL round
    evaluation: tuple[EpisodeSeeds, ...]  # the flights the run reports (flight.npz)

    def __post_init__(self) -> None:
        """Raises ConfigError for no evaluation flight, or an evaluation seed a training episode has."""
        if not self.evaluation:
            raise ConfigError("a run needs at least one evaluation flight")
        trained = {s for seeds in self.trained_on for s in seeds}
        if any(s in trained for seeds in self.evaluation for s in seeds):
            raise ConfigError("an evaluation flight shares a seed with a training episode")

    @property
    def trained_on(self) -> tuple[EpisodeSeeds, ...]:
        """Every episode the final model was trained on, in data.npz's order (exploration, rounds)."""
        return (*self.exploration, *self.training)


def _fresh(seed: int, stream: int, used: set[int], count: int) -> tuple[EpisodeSeeds, ...]:
    """`count` episodes of `stream`, skipping any that shares a seed with `used` (which grows)."""
    chosen = []
    for index in itertools.count():
        if len(chosen) == count:
            return tuple(chosen)
        seeds = stream_seeds(seed, (stream, index))
        if not used.intersection(seeds):
            chosen.append(seeds)
            used.update(seeds)


def run_seeds(seed: int, exploration: int, rounds: int, evaluation: int) -> RunSeeds:
    """The seeds of a run with `exploration` episodes (0 for the oracle), `rounds` training flights and
    `evaluation` evaluation flights."""
    explored = tuple(episode_seeds(seed, i) for i in range(exploration))
    used = {s for seeds in explored for s in seeds}
    training = _fresh(seed, TRAINING, used, rounds)
    return RunSeeds(explored, training, _fresh(seed, EVALUATION, used, evaluation))
