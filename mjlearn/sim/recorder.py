"""The recorder: a rollout callback that turns episodes into a `Dataset`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

import mjlearn
from mjlearn.core.budgets import AddressReserve
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.data.meta import Observing, thrust_names
from mjlearn.errors import DatasetError
from mjlearn.robots import Robot
from mjlearn.robots.variation import PhysicsDraw
from mjlearn.sim.loop import BaseCallback, EpisodeRecord, Transition

RESERVE_FACTOR = 2  # a dataset's arrays and the checks and copies of building and writing it
RESERVE_SLACK = 16 << 20  # bytes: the metadata, a write's buffers
REFERENCE_OFFSET = "reference_offset"  # a tracking task's (H + 1, 3) reference minus the robot's position
REFERENCE_UNIT = "m"


def reference_channels(points: int) -> tuple[str, ...]:
    """The dataset channels holding a reference of `points` rows (now and the next points - 1 control
    steps), relative to the robot as the observation's `reference_offset`: row-major, x, y, z per point."""
    return tuple(f"{REFERENCE_OFFSET}_{k}_{axis}" for k in range(points) for axis in "xyz")


def recorded_reference(dataset: Dataset, episode: int) -> np.ndarray | None:
    """(T + 1, H + 1, 3) the reference minus the robot's position at each state of one episode, as
    recorded from a tracking task's observation; None for data recorded without one (a hover)."""
    names = [c for c in dataset.meta.channels if c.startswith(REFERENCE_OFFSET + "_")]
    if not names:
        return None
    points = len(names) // 3
    columns = [dataset.meta.channels.index(c) for c in reference_channels(points)]
    return dataset.episode_channels(episode)[:, columns].reshape(-1, points, 3)


def simulated_meta(
    robot: Robot, observer: Observing, task: str | None, controller: str, **fields
) -> DatasetMeta:
    """The metadata of episodes simulated on `robot` under `controller` in `task`, seen through
    `observer`: `DatasetMeta.made_on` with the robot's identity and its own control and physics periods
    (what `collect` and a run's flights record); `fields`: the rest."""
    return DatasetMeta.made_on(
        robot.identity,
        robot.control_dt,
        robot.physics_dt,
        observer,
        task=task,
        controller=controller,
        **fields,
    )


class Recorder(BaseCallback):
    """Collects every episode's states, sensor observations and actions.

    The observation column is the loop's "measured" entry when an observer is used, else the state.
    Actions are the ones decided at each step (what a robot's log holds); with control latency they act
    later (the dataset's `observation`/robot metadata say how many steps). Each episode's physics draw
    (`FlyerTask.physics_draw`) is kept for the dataset metadata when the robot randomises its physics.
    A tracking task's reference relative to the robot (`reference_offset`, now and next H points) is
    kept as the dataset's channels (`reference_channels`; `recorded_reference` reads it back).
    """

    def __init__(self, meta: DatasetMeta = DatasetMeta(), reserve: AddressReserve | None = None):
        """`reserve`: address space held back as the episodes are recorded (RESERVE_FACTOR times their
        bytes) and given back when the dataset is built, so that it can be built after memory ran out."""
        self.meta = meta
        self.reserve = reserve
        self._bytes = 0  # of the episodes' arrays
        # one tuple (states, observations, actions, record, physics draw, reference rows or None) per
        # finished episode: a single append, so a KeyboardInterrupt can never leave a half-added one
        self._episodes: list[
            tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeRecord, PhysicsDraw | None, np.ndarray | None]
        ] = []

    @property
    def records(self) -> list[EpisodeRecord]:
        """What happened in each finished episode."""
        return [episode[3] for episode in self._episodes]

    @staticmethod
    def _seen(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.asarray(observation.get("measured", observation["state"]), dtype=float)

    def _keep_reference(self, observation: Mapping[str, np.ndarray]) -> None:
        if self._ep_references is not None:
            self._ep_references.append(np.asarray(observation[REFERENCE_OFFSET], dtype=float).ravel())

    def on_episode_start(self, env, observation) -> None:
        spec = env.action_spec()
        self._bounds = (spec.minimum, spec.maximum)  # actions are stored as applied: clipped, like the task
        self._ep_states = [np.asarray(observation["state"], dtype=float)]
        self._ep_observations = [self._seen(observation)]
        self._ep_actions: list[np.ndarray] = []
        self._ep_references = [] if REFERENCE_OFFSET in observation else None
        self._keep_reference(observation)
        task = env.task
        randomised = getattr(task, "variation", None) is not None
        self._ep_physics = task.physics_draw if randomised else None

    def after_control_step(self, transition: Transition) -> None:
        self._ep_states.append(np.asarray(transition.next_observation["state"], dtype=float))
        self._ep_observations.append(self._seen(transition.next_observation))
        self._keep_reference(transition.next_observation)
        low, high = self._bounds
        self._ep_actions.append(np.minimum(np.maximum(transition.action, low), high))  # np.clip, 3x cheaper

    def keep(self, episodes: int) -> None:
        """Keep only the first `episodes` finished episodes (freeing the others)."""
        del self._episodes[episodes:]
        self._bytes = sum(_nbytes(episode) for episode in self._episodes)

    def discard_episode(self) -> None:
        """Forget the episode in progress, if any (one an interrupt or an error cut short): only whole
        episodes are recorded, and its rows are freed."""
        self._ep_states, self._ep_observations, self._ep_actions = [], [], []
        self._ep_references = None

    def on_episode_end(self, record: EpisodeRecord) -> None:
        actions = np.stack(self._ep_actions) if self._ep_actions else np.zeros((0, self._bounds[0].size))
        states, observations = np.stack(self._ep_states), np.stack(self._ep_observations)
        references = None if self._ep_references is None else np.stack(self._ep_references)
        self.add_episode(states, observations, actions, record, self._ep_physics, references)

    def add_episode(
        self,
        states: np.ndarray,
        observations: np.ndarray,
        actions: np.ndarray,
        record: EpisodeRecord,
        physics: PhysicsDraw | None = None,
        references: np.ndarray | None = None,
    ) -> None:
        """Add a whole episode (T+1 states and observations, T actions, its physics draw when the robot
        randomises, and on a tracking task its (T+1, 3 (H + 1)) reference rows), as the fast path does."""
        episode = (states, observations, actions, record, physics, references)
        self._episodes.append(episode)
        self._bytes += _nbytes(episode)
        if self.reserve is not None:
            self.reserve.hold(RESERVE_FACTOR * self._bytes + RESERVE_SLACK)

    def dataset(self, **fields) -> Dataset:
        """The episodes recorded so far, with `fields` of DatasetMeta set on the recorder's meta (the
        reserve given back first)."""
        if self.reserve is not None:
            self.reserve.release()
        draws = [episode[4] for episode in self._episodes]
        widths = {episode[2].shape[1] for episode in self._episodes}
        if len(widths) == 1 and "action_names" not in fields and len(self.meta.action_names) not in widths:
            fields["action_names"] = thrust_names(widths.pop())  # the actuators it recorded
        references = self._reference_fields(fields)
        meta = self.meta.replace(
            mjlearn_version=mjlearn.__version__,
            **fields,
            end_reasons=tuple(r.end_reason for r in self.records),
            physics_draws=tuple(d and d.to_json() for d in draws) if any(draws) else (),
        )
        return Dataset.from_episodes([episode[:3] for episode in self._episodes], meta, channels=references)

    def _reference_fields(self, fields: dict) -> list[np.ndarray] | None:
        """Each episode's reference rows, with the channels that name them added to `fields`; None where
        no episode has a reference. Raises DatasetError for episodes of which only some have one, or
        references of different lengths (episodes of different tasks in one recorder)."""
        rows = [episode[5] for episode in self._episodes]
        if all(r is None for r in rows):
            return None
        widths = {None if r is None else r.shape[1] for r in rows}
        if len(widths) != 1:
            raise DatasetError(
                f"recorded episodes hold references of different widths {sorted(widths, key=str)} "
                "(None: no reference): record one task's episodes in one dataset"
            )
        names = reference_channels(widths.pop() // 3)
        fields["channels"], fields["channel_units"] = names, (REFERENCE_UNIT,) * len(names)
        return rows


def _nbytes(episode: tuple) -> int:
    """Bytes of a recorded episode's arrays."""
    return sum(a.nbytes for a in (*episode[:3], episode[5]) if a is not None)
