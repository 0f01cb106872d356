"""Lockstep flights: K episodes stepped side by side, their decisions made in one call per control step.

Each episode is a `loop.Episode`, exactly as `run_episode` flies it (its own environment, physics,
sensors, latency and callbacks); a batch controller decides for all episodes still flying at once
(mjlearn.mpc.lockstep.LockstepMPC: one batched planner call), then each steps its own physics. An
episode that ends (time limit, tilt, leaving the box) drops out of the batch; the others fly on.
Nothing one episode does reaches another's state, so each is deterministic given its seeds whatever
else flies beside it.

A decision's wall time is the batch's, so an episode that delays actions by its decision time
(`compute_delay`) cannot fly in lockstep.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np

from mjlearn.errors import ConfigError
from mjlearn.sim.loop import Controller, Episode, EpisodeRecord


class BatchController(Protocol):
    """Decides for several episodes at once; `controllers[i]` is episode i's own (reset by it)."""

    controllers: Sequence[Controller]

    def act(
        self, active: Sequence[int], observations: Sequence[Mapping[str, np.ndarray]]
    ) -> list[np.ndarray]:
        """The actions of the episodes `active` (indices into `controllers`), on their observations."""
        ...


def run_lockstep(episodes: Sequence[Episode], controller: BatchController) -> list[EpisodeRecord]:
    """Fly `episodes` side by side under `controller`, each until it ends; their records, in order.

    Raises ConfigError when episode i's controller is not `controller.controllers[i]`, or an episode
    delays actions by its decision time (`compute_delay`).
    """
    if len(episodes) != len(controller.controllers):
        raise ConfigError(
            f"lockstep flies one episode per controller: {len(episodes)} episodes, "
            f"{len(controller.controllers)} controllers"
        )
    for index, episode in enumerate(episodes):
        if episode.controller is not controller.controllers[index]:
            raise ConfigError(f"lockstep episode {index} is flown by another controller than the batch's")
        if episode.compute_delay:
            raise ConfigError("compute_delay needs each decision's own wall time: fly it without lockstep")
    for episode in episodes:
        episode.start()
    active = [index for index, episode in enumerate(episodes) if not episode.done]
    while active:
        actions = controller.act(active, [episodes[index].view() for index in active])
        for index, action in zip(active, actions):
            episodes[index].step(action)
        active = [index for index in active if not episodes[index].done]
    return [episode.record() for episode in episodes]
