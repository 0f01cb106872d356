"""The recorder: a rollout callback that turns episodes into a `Dataset`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

import mjlearn
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.loop import BaseCallback, EpisodeRecord, Transition
from mjlearn.robots.variation import PhysicsDraw


class Recorder(BaseCallback):
    """Collects every episode's states, sensor observations and actions.

    The observation column is the loop's "measured" entry when an observer is used, else the state.
    Actions are the ones decided at each step (what a robot's log holds); with control latency they act
    later (the dataset's `observation`/robot metadata say how many steps). Each episode's physics draw
    (`FlyerTask.physics_draw`) is kept for the dataset metadata when the robot randomises its physics.
    """

    def __init__(self, meta: DatasetMeta = DatasetMeta()):
        self.meta = meta
        # one tuple (states, observations, actions, record, physics draw) per finished episode: a single
        # append, so a KeyboardInterrupt can never leave a half-added episode behind
        self._episodes: list[
            tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeRecord, PhysicsDraw | None]
        ] = []

    @property
    def records(self) -> list[EpisodeRecord]:
        """What happened in each finished episode."""
        return [episode[3] for episode in self._episodes]

    @staticmethod
    def _seen(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.asarray(observation.get("measured", observation["state"]), dtype=float)

    def on_episode_start(self, env, observation) -> None:
        spec = env.action_spec()
        self._bounds = (spec.minimum, spec.maximum)  # actions are stored as applied: clipped, like the task
        self._ep_states = [np.asarray(observation["state"], dtype=float)]
        self._ep_observations = [self._seen(observation)]
        self._ep_actions: list[np.ndarray] = []
        task = env.task
        randomised = getattr(task, "variation", None) is not None
        self._ep_physics = task.physics_draw if randomised else None

    def after_control_step(self, transition: Transition) -> None:
        self._ep_states.append(np.asarray(transition.next_observation["state"], dtype=float))
        self._ep_observations.append(self._seen(transition.next_observation))
        low, high = self._bounds
        self._ep_actions.append(np.minimum(np.maximum(transition.action, low), high))  # np.clip, 3x cheaper

    def on_episode_end(self, record: EpisodeRecord) -> None:
        actions = np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, 4))
        states, observations = np.stack(self._ep_states), np.stack(self._ep_observations)
        self.add_episode(states, observations, actions, record, self._ep_physics)

    def add_episode(
        self,
        states: np.ndarray,
        observations: np.ndarray,
        actions: np.ndarray,
        record: EpisodeRecord,
        physics: PhysicsDraw | None = None,
    ) -> None:
        """Add a whole episode (T+1 states and observations, T actions, its physics draw when the robot
        randomises), as the fast path does."""
        self._episodes.append((states, observations, actions, record, physics))

    def dataset(self, **fields) -> Dataset:
        """The episodes recorded so far, with `fields` of DatasetMeta set on the recorder's meta."""
        draws = [episode[4] for episode in self._episodes]
        meta = self.meta.replace(
            mjlearn_version=mjlearn.__version__,
            **fields,
            end_reasons=tuple(r.end_reason for r in self.records),
            physics_draws=tuple(d and d.to_json() for d in draws) if any(draws) else (),
        )
        return Dataset.from_episodes([episode[:3] for episode in self._episodes], meta)
