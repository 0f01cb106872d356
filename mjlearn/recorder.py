"""The recorder: a rollout callback that turns episodes into a `Dataset`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

import mjlearn
from mjlearn.data import Dataset
from mjlearn.rollout import BaseCallback, EpisodeRecord, Transition
from mjlearn.state import STATE_NAMES, STATE_UNITS


class Recorder(BaseCallback):
    """Collects every episode's states, sensor observations and actions.

    The observation column is the loop's "measured" entry when an observer is used, else the state.
    """

    def __init__(self, metadata: Mapping | None = None):
        self.metadata = dict(metadata or {})
        self._states: list[np.ndarray] = []
        self._observations: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._lengths: list[int] = []
        self.records: list[EpisodeRecord] = []

    @staticmethod
    def _seen(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.asarray(observation.get("measured", observation["state"]), dtype=float)

    def on_episode_start(self, env, observation) -> None:
        self._ep_states = [np.asarray(observation["state"], dtype=float)]
        self._ep_observations = [self._seen(observation)]
        self._ep_actions: list[np.ndarray] = []

    def after_control_step(self, transition: Transition) -> None:
        self._ep_states.append(np.asarray(transition.next_observation["state"], dtype=float))
        self._ep_observations.append(self._seen(transition.next_observation))
        self._ep_actions.append(transition.action)

    def on_episode_end(self, record: EpisodeRecord) -> None:
        self._states.append(np.stack(self._ep_states))
        self._observations.append(np.stack(self._ep_observations))
        self._actions.append(np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, 4)))
        self._lengths.append(len(self._ep_actions))
        self.records.append(record)

    def dataset(self, **metadata) -> Dataset:
        """The episodes recorded so far, with `metadata` added to the record."""
        meta = {
            "variables": list(STATE_NAMES),
            "units": list(STATE_UNITS),
            "state_variables": list(STATE_NAMES),
            "mjlearn_version": mjlearn.__version__,
            **self.metadata,
            **metadata,
            "end_reasons": [r.end_reason for r in self.records],
        }
        width = self._observations[0].shape[1] if self._observations else len(meta["variables"])
        return Dataset(
            states=np.concatenate(self._states) if self._states else np.zeros((0, 12)),
            observations=np.concatenate(self._observations) if self._observations else np.zeros((0, width)),
            actions=np.concatenate(self._actions) if self._actions else np.zeros((0, 4)),
            lengths=np.array(self._lengths, dtype=np.int64),
            metadata=meta,
        )
