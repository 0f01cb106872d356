"""Transition datasets: episodes of states, observations and actions, and their file format.

File format (`.npz`, format version 1), arrays with episodes stored back to back:
- `states`       (S, 12) float64: ground-truth 12-state (eq. 10), T_e + 1 rows per episode
- `observations` (S, d)  float64: what the sensors saw, same rows as `states`
- `actions`      (A, 4)  float64: thrusts applied (N), T_e rows per episode
- `lengths`      (E,)    int64:   control steps T_e per episode (S = A + E)
- `channels`     (S, k)  float64: extra inputs named in `meta.channels` (an imported log's step
                                   duration `dt`, battery `vbat`), same rows as `states`; k may be 0
- `metadata`     ()      str:     JSON record: format, version, and the fields of `DatasetMeta`
                                   (robot, control_dt, variables and units of `observations`, action
                                   unit and range, channels, flights, controller, seed, end_reasons,
                                   an imported log's source file and SHA-256, ...)
Transitions never cross an episode boundary: (x_t, u_t, x_{t+1}) are taken within each episode.

`Dataset.load` trusts nothing it has not checked: each array's header (kind, shape) is read and checked
against the others and against its real size in the file before any array is read, so a damaged or
hostile file (wrong types, a header claiming 1e11 rows) is refused with a DatasetError, not a
MemoryError; then the metadata's types, the values' finiteness and the robot it was made for.

Imported real logs have no ground truth: their `states` have 0 columns (`meta.state_variables` is
empty). Files written before `channels` existed read back with k = 0.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from mjlearn.core.fileio import atomic_write, check_input_file, dumps
from mjlearn.data.meta import DatasetMeta
from mjlearn.errors import ConfigError, DatasetError, check_steps
from mjlearn.robots.digest import RobotIdentity

FORMAT = "mjlearn.dataset"
VERSION = 1
_ARRAYS = ("states", "observations", "actions", "lengths")
_KINDS = {
    "states": "f",
    "observations": "f",
    "actions": "f",
    "lengths": "iu",
    "channels": "f",
    "metadata": "U",
}
_HEADER_READERS = {
    (1, 0): np.lib.format.read_array_header_1_0,
    (2, 0): np.lib.format.read_array_header_2_0,
}
_MAX_DEFLATE_RATIO = 1100  # deflate cannot expand more than ~1032:1, so a member claiming more lies
PER_EPISODE_META = ("end_reasons", "physics_draws")  # DatasetMeta fields with one entry per episode
SPLIT_GAP = 25  # control steps dropped between time blocks: the longest k-step horizon reported (k = 25)


@dataclass(frozen=True, eq=False)
class Dataset:
    """Episodes of transitions; see the module docstring for the layout."""

    states: np.ndarray  # (S, 12) ground-truth states
    observations: np.ndarray  # (S, d) sensor observations
    actions: np.ndarray  # (A, 4) actions
    lengths: np.ndarray  # (E,) control steps per episode
    meta: DatasetMeta = DatasetMeta()  # what the data are (robot, variables, how they were gathered)
    channels: np.ndarray | None = None  # (S, k) extra inputs named in meta.channels (None: k = 0)

    def __post_init__(self) -> None:
        if not isinstance(self.meta, DatasetMeta):
            raise DatasetError(f"meta must be a DatasetMeta, got {type(self.meta).__name__}")
        if self.channels is None:
            object.__setattr__(self, "channels", np.zeros((self.states.shape[0], 0)))
        if self.channels.shape != (self.states.shape[0], len(self.meta.channels)):
            raise DatasetError(
                f"channels must be one row per state with one column per named channel "
                f"({self.states.shape[0]}, {len(self.meta.channels)}), got {self.channels.shape}"
            )
        if self.meta.flights and len(self.meta.flights) != np.asarray(self.lengths).size:
            raise DatasetError(
                f"metadata names the flight of {len(self.meta.flights)} episodes; the data hold "
                f"{np.asarray(self.lengths).size}"
            )
        lengths = np.asarray(self.lengths)
        if lengths.ndim != 1 or np.any(lengths < 0):
            raise DatasetError(f"lengths must be a 1-d array of non-negative step counts, got {lengths!r}")
        n_actions, n_states = int(lengths.sum()), int(lengths.sum() + lengths.size)
        if self.actions.ndim != 2 or self.actions.shape[1] != len(self.meta.action_names):
            raise DatasetError(
                f"actions must have one column per named action {list(self.meta.action_names)}, got "
                f"shape {self.actions.shape}"
            )
        if self.actions.shape[0] != n_actions or self.states.shape[0] != n_states:
            raise DatasetError(
                f"episode lengths {lengths.sum()} steps in {lengths.size} episodes need {n_actions} "
                f"actions and {n_states} states, got {self.actions.shape[0]} and {self.states.shape[0]}"
            )
        if self.observations.shape[0] != n_states:
            raise DatasetError(
                f"observations must have one row per state ({n_states}), got {self.observations.shape[0]}"
            )

    # -- structure -------------------------------------------------------------------------------
    @property
    def n_episodes(self) -> int:
        return int(self.lengths.size)

    @property
    def n_transitions(self) -> int:
        return int(self.lengths.sum())

    @property
    def variables(self) -> tuple[str, ...]:
        """Names of the observation columns."""
        return self.meta.variables

    @property
    def robot(self) -> str:
        return self.meta.robot

    @property
    def seconds(self) -> float:
        """Flight time in the dataset."""
        return self.n_transitions * self.meta.control_dt

    @classmethod
    def from_episodes(
        cls,
        episodes: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
        meta: DatasetMeta,
        width: int | None = None,
        channels: Sequence[np.ndarray] | None = None,
    ) -> Dataset:
        """Episodes of (T+1 states, T+1 observations, T actions) stored back to back.

        `channels`: one (T+1, k) array per episode for the channels `meta` names (default: none).
        `width` (observation columns) is needed only when there are no episodes (default: the meta's).
        """
        k = len(meta.channels)
        if not episodes:
            width = len(meta.variables) if width is None else width
            n_state = len(meta.state_variables)
            return cls(
                np.zeros((0, n_state)),
                np.zeros((0, width)),
                np.zeros((0, len(meta.action_names))),
                np.zeros(0, np.int64),
                meta,
                np.zeros((0, k)),
            )
        states, observations, actions = zip(*episodes)
        return cls(
            states=np.concatenate(states),
            observations=np.concatenate(observations),
            actions=np.concatenate(actions),
            lengths=np.array([a.shape[0] for a in actions], dtype=np.int64),
            meta=meta,
            channels=None if channels is None or k == 0 else np.concatenate(channels),
        )

    def _offsets(self) -> tuple[np.ndarray, np.ndarray]:
        action_start = np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(int)
        state_start = action_start + np.arange(self.n_episodes)
        return state_start, action_start

    def episode(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(states (T+1, 12), observations (T+1, d), actions (T, nu)) of one episode."""
        s0, a0 = (o[index] for o in self._offsets())
        t = int(self.lengths[index])
        return self.states[s0 : s0 + t + 1], self.observations[s0 : s0 + t + 1], self.actions[a0 : a0 + t]

    def episode_channels(self, index: int) -> np.ndarray:
        """(T+1, k) channel rows of one episode, aligned with its states."""
        s0 = self._offsets()[0][index]
        return self.channels[s0 : s0 + int(self.lengths[index]) + 1]

    def _transition_starts(self) -> np.ndarray:
        keep = np.ones(self.states.shape[0], dtype=bool)
        state_start, _ = self._offsets()
        keep[state_start + self.lengths] = False  # the last state of an episode starts no transition
        return np.flatnonzero(keep)

    def transitions(
        self, source: Literal["observations", "states"] = "observations"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_t, u_t, x_{t+1}) within episodes, from `observations` or ground-truth `states`."""
        if source not in ("observations", "states"):
            raise ConfigError(f"source must be 'observations' or 'states', got {source!r}")
        rows = getattr(self, source)
        before = self._transition_starts()
        return rows[before], self.actions, rows[before + 1]

    def transition_channels(self) -> np.ndarray:
        """(n, k) channels at the start x_t of each transition, in `transitions()` order."""
        return self.channels[self._transition_starts()]

    @property
    def flight_ids(self) -> np.ndarray:
        """(E,) the flight of each episode: `meta.flights`, or one flight per episode."""
        if self.meta.flights:
            return np.asarray(self.meta.flights, dtype=np.int64)
        return np.arange(self.n_episodes, dtype=np.int64)

    @property
    def n_flights(self) -> int:
        return int(np.unique(self.flight_ids).size)

    # -- combining -------------------------------------------------------------------------------
    def select(self, episodes) -> Dataset:
        """A dataset holding only the given episodes, in the given order."""
        episodes = [int(i) for i in episodes]
        parts = [self.episode(i) for i in episodes]
        per_episode = {
            key: tuple(values[i] for i in episodes)
            for key in (*PER_EPISODE_META, "flights")
            if (values := getattr(self.meta, key))
        }
        return Dataset.from_episodes(
            parts,
            self.meta.replace(**per_episode),
            width=self.observations.shape[1],
            channels=[self.episode_channels(i) for i in episodes],
        )

    def with_channels(self, names: Sequence[str]) -> Dataset:
        """The same episodes holding only the channels `names`, in that order: a tracking flight's
        reference dropped, say, to join data recorded without one. Raises DatasetError for a channel
        the dataset does not hold."""
        names = tuple(names)
        missing = sorted(set(names) - set(self.meta.channels))
        if missing:
            raise DatasetError(f"the dataset holds no channels {missing} (it has {list(self.meta.channels)})")
        columns = [self.meta.channels.index(name) for name in names]
        units = tuple(self.meta.channel_units[i] for i in columns)
        meta = self.meta.replace(channels=names, channel_units=units)
        return replace(self, meta=meta, channels=self.channels[:, columns])

    def acting(self, delay: int) -> Dataset:
        """The episodes with each step paired with the action that acted in it, not the one decided.

        On a robot whose decisions act `delay` control steps later (its `control_latency`), step t is
        driven by the action decided at t - delay: each episode keeps observations from step `delay` on
        and actions up to `delay` steps before its end. Its first `delay` steps (driven by the action
        in place before the first decision) and its last `delay` decisions (which never acted) are
        dropped, and episodes of no more than `delay` steps with them. `delay` 0 returns the dataset.
        Raises ConfigError unless `delay` is a whole number >= 0.
        """
        if check_steps("action delay", delay) == 0:
            return self
        kept = [e for e in range(self.n_episodes) if self.lengths[e] > delay]
        data = self.select(kept)
        parts, channels = [], []
        for e in range(data.n_episodes):
            states, observations, actions = data.episode(e)
            parts.append((states[delay:], observations[delay:], actions[: actions.shape[0] - delay]))
            channels.append(data.episode_channels(e)[delay:])
        return Dataset.from_episodes(parts, data.meta, width=self.observations.shape[1], channels=channels)

    def splits_in_time(self, parts: int) -> bool:
        """Whether `split` into `parts` parts cuts time blocks (fewer flights than parts), not flights."""
        return self.n_flights < parts

    def split(self, fractions=(0.8, 0.1, 0.1), seed: int = 0, gap: int = SPLIT_GAP) -> tuple[Dataset, ...]:
        """Split into parts of the given fractions: by whole flights, or by time where flights are too few.

        With at least one flight per part, whole flights (shuffled by `seed`) go to each part. Simulated
        episodes are each their own flight; an imported log's episodes (continuous runs) keep their
        flight together, so no flight is both trained and tested on. With fewer flights than parts (one
        long flight), the log is cut into contiguous time blocks in recorded order (the first part
        earliest), of the given fractions of its steps, with `gap` steps dropped at each cut so that no
        part's window or history reaches into the steps next to another part's; `seed` plays no part.
        Raises ConfigError for fractions that are negative or do not sum to 1, and for a log too short
        to give every asked-for part a step once the gaps are dropped.
        """
        fractions = np.asarray(fractions, dtype=float)
        if np.any(fractions < 0) or not np.isclose(fractions.sum(), 1.0):
            raise ConfigError(f"split fractions must be non-negative and sum to 1, got {fractions.tolist()}")
        if self.splits_in_time(len(fractions)):
            return self._split_in_time(fractions, check_steps("split gap", gap))
        flights = self.flight_ids
        unique = np.unique(flights)
        order = unique[np.random.default_rng(seed).permutation(unique.size)]
        bounds = np.concatenate([[0], np.cumsum(_part_sizes(fractions, unique.size))])
        episodes_of: dict[int, list[int]] = {}
        for episode, flight in enumerate(flights.tolist()):
            episodes_of.setdefault(flight, []).append(episode)
        return tuple(
            self.select([e for f in order[a:b].tolist() for e in episodes_of[f]])
            for a, b in zip(bounds[:-1], bounds[1:])
        )

    def _split_in_time(self, fractions: np.ndarray, gap: int) -> tuple[Dataset, ...]:
        """Contiguous blocks of the transitions in recorded order, `gap` transitions apart."""
        usable = self.n_transitions - gap * (len(fractions) - 1)
        sizes = _part_sizes(fractions, max(usable, 0))
        if usable < np.count_nonzero(fractions) or np.any(sizes[fractions > 0] == 0):
            raise ConfigError(
                f"{self.n_flights} flight(s) of {self.n_transitions} steps are too short to split in time "
                f"into {len(fractions)} blocks {gap} steps apart; record a longer flight or more flights"
            )
        starts = np.concatenate([[0], np.cumsum(sizes[:-1] + gap)])
        return tuple(self._time_block(int(a), int(a + n)) for a, n in zip(starts, sizes))

    def _time_block(self, start: int, stop: int) -> Dataset:
        """The transitions [start, stop) of the recorded order, as pieces of the episodes they lie in."""
        parts, channels, kept = [], [], []
        _, action_start = self._offsets()
        for e in range(self.n_episodes):
            a = max(start - int(action_start[e]), 0)
            b = min(stop - int(action_start[e]), int(self.lengths[e]))
            if b <= a:
                continue
            states, observations, actions = self.episode(e)
            parts.append((states[a : b + 1], observations[a : b + 1], actions[a:b]))
            channels.append(self.episode_channels(e)[a : b + 1])
            kept.append(e)
        per_episode = {
            key: tuple(values[e] for e in kept)
            for key in PER_EPISODE_META
            if (values := getattr(self.meta, key))
        }
        meta = self.meta.replace(**per_episode, flights=tuple(int(self.flight_ids[e]) for e in kept))
        return Dataset.from_episodes(parts, meta, width=self.observations.shape[1], channels=channels)

    def concatenate(self, *others: Dataset) -> Dataset:
        """This dataset's episodes followed by the others' (same robot and variables required)."""
        for other in others:
            for key in ("robot", "variables", "control_dt", "action_unit", "channels"):
                if getattr(other.meta, key) != getattr(self.meta, key):
                    raise DatasetError(
                        f"cannot concatenate datasets with different {key}: "
                        f"{getattr(self.meta, key)!r} and {getattr(other.meta, key)!r}"
                    )
            self.meta.robot_identity.check(
                other.meta.robot_identity, "a dataset to concatenate", DatasetError
            )
        sets = (self, *others)
        per_episode = {
            key: tuple(v for d in sets for v in (getattr(d.meta, key) or (None,) * d.n_episodes))
            for key in PER_EPISODE_META
        }
        if not any(d.meta.physics_draws for d in sets):
            per_episode["physics_draws"] = ()
        flights, offset = [], 0
        for d in sets:  # flights stay distinct across the datasets
            flights.extend(int(f) + offset for f in d.flight_ids)
            offset += int(d.flight_ids.max(initial=-1)) + 1
        meta = self.meta.replace(
            **per_episode,
            sources=tuple(d.meta.controller for d in sets),
            flights=tuple(flights) if any(d.meta.flights for d in sets) else (),
        )
        return replace(
            self,
            states=np.concatenate([d.states for d in sets]),
            observations=np.concatenate([d.observations for d in sets]),
            actions=np.concatenate([d.actions for d in sets]),
            lengths=np.concatenate([d.lengths for d in sets]),
            meta=meta,
            channels=np.concatenate([d.channels for d in sets]),
        )

    # -- files -----------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically to `path` (.npz); returns the path. Raises DatasetError, writing nothing, for
        data that `load` would refuse: a NaN or infinite value, a control period that is not finite."""
        path = Path(path)
        self._check_finite(path)
        meta = {"format": FORMAT, "version": VERSION, **self.meta.to_json()}
        with atomic_write(path) as handle:
            np.savez(
                handle,
                states=self.states,
                observations=self.observations,
                actions=self.actions,
                lengths=self.lengths.astype(np.int64),
                channels=self.channels,
                metadata=np.array(dumps(meta)),
            )
        return path

    def _check_finite(self, path: Path) -> None:
        """Raise DatasetError naming the first value that is not finite (its array, row and column)."""
        if not math.isfinite(self.meta.control_dt):
            raise DatasetError(f"not writing {path.name}: control_dt is {self.meta.control_dt}, not finite")
        columns = {
            "states": self.meta.state_variables,
            "observations": self.meta.variables,
            "actions": self.meta.action_names,
            "channels": self.meta.channels,
        }
        for name, names in columns.items():
            values = getattr(self, name)
            bad = np.argwhere(~np.isfinite(values))
            if bad.size:
                row, column = (int(i) for i in bad[0])
                label = names[column] if column < len(names) else f"column {column}"
                raise DatasetError(
                    f"not writing {path.name}: {name} row {row} ({label}) is {values[row, column]}; "
                    "a dataset holds finite values only"
                )

    @classmethod
    def load(cls, path: str | os.PathLike[str], robot: str | RobotIdentity | None = None) -> Dataset:
        """Read a dataset, refusing missing, corrupt, hostile or foreign files, and another robot's data:
        `robot` is a name, or a RobotIdentity (`Robot.identity`) whose MJCF digest must match too."""
        path = check_input_file(path, "dataset file", "a .npz made by mjlearn collect", DatasetError)
        try:
            _check_headers(path)
            with np.load(path, allow_pickle=False) as archive:
                arrays = {k: archive[k] for k in _ARRAYS}
                if "channels" in archive.files:
                    arrays["channels"] = archive["channels"]
                meta = json.loads(str(archive["metadata"]))
        except DatasetError:
            raise
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as error:
            raise DatasetError(
                f"{path.name} is truncated or corrupt ({type(error).__name__}: {error})"
            ) from None
        if not isinstance(meta, dict):
            raise DatasetError(f"{path.name} is not an mjlearn dataset (its metadata is not a JSON object)")
        if meta.get("format") != FORMAT:
            raise DatasetError(f"{path.name} is not an mjlearn dataset (format {meta.get('format')!r})")
        if meta.get("version") != VERSION:
            raise DatasetError(
                f"{path.name} has dataset format version {meta.get('version')!r}; this mjlearn reads version {VERSION}"
            )
        meta.pop("format")
        meta.pop("version")
        info = DatasetMeta.from_json(meta, path.name)
        if robot is not None:
            wanted = robot if isinstance(robot, RobotIdentity) else RobotIdentity(str(robot))
            wanted.check(info.robot_identity, path.name, DatasetError)
        if len(info.variables) != arrays["observations"].shape[1]:
            raise DatasetError(
                f"{path.name}: metadata names {len(info.variables)} observation variables for "
                f"{arrays['observations'].shape[1]} columns"
            )
        dataset = cls(meta=info, **arrays)
        arrays = (dataset.states, dataset.observations, dataset.actions, dataset.channels)
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise DatasetError(f"{path.name} contains NaN or inf values")
        return dataset


def _part_sizes(fractions: np.ndarray, n: int) -> np.ndarray:
    """Items per part: the fractions of `n`, rounded down, the rest to the largest part, and one moved
    from the largest to every asked-for part (fraction > 0) that would otherwise get none."""
    counts = np.floor(fractions * n).astype(int)
    counts[np.argmax(fractions)] += n - counts.sum()
    for i in np.flatnonzero((counts == 0) & (fractions > 0)):
        donor = int(np.argmax(counts))
        if counts[donor] > 1:
            counts[donor] -= 1
            counts[i] += 1
    return counts


def _check_headers(path: Path) -> None:
    """Refuse a dataset whose arrays are missing, of the wrong kind, inconsistent in shape or larger than
    the file can hold, from the .npy headers alone (nothing is allocated). Raises DatasetError."""
    with zipfile.ZipFile(path) as archive:
        members = {Path(info.filename).stem: info for info in archive.infolist()}
        missing = [k for k in (*_ARRAYS, "metadata") if k not in members]
        if missing:
            raise DatasetError(f"{path.name} is not an mjlearn dataset: it lacks {', '.join(missing)}")
        shapes = {}
        for name, kinds in _KINDS.items():
            if name not in members:  # channels: absent in files written before they existed
                continue
            info = members[name]
            with archive.open(info) as handle:
                version = np.lib.format.read_magic(handle)
                if version not in _HEADER_READERS:
                    raise DatasetError(
                        f"{path.name}: array {name!r} has .npy format {version}, expected 1.0 or 2.0"
                    )
                shape, _, dtype = _HEADER_READERS[version](handle)
                header = handle.tell()
            if dtype.kind not in kinds or dtype.hasobject:
                raise DatasetError(f"{path.name}: array {name!r} holds {dtype}, expected kind {kinds!r}")
            size = header + int(np.prod(shape, dtype=object)) * dtype.itemsize
            ratio = 1 if info.compress_type == zipfile.ZIP_STORED else _MAX_DEFLATE_RATIO
            if info.file_size != size or size > ratio * max(info.compress_size, 1) + header:
                raise DatasetError(
                    f"{path.name}: array {name!r} claims shape {shape} ({size} bytes) but the file holds "
                    f"{info.file_size} bytes for it: truncated, corrupt or hostile"
                )
            shapes[name] = shape
    _check_shapes(path, shapes)


def _check_shapes(path: Path, shapes: dict[str, tuple[int, ...]]) -> None:
    states, observations, actions, lengths = (shapes[k] for k in _ARRAYS)
    rows = (states or (0,))[0]
    channels = shapes.get("channels", (rows, 0))
    expected = {
        "states": len(states) == 2 and states[1] in (0, 12),  # 0 columns: a real log, no ground truth
        "observations": len(observations) == 2 and observations[0] == rows,
        "actions": len(actions) == 2 and actions[1] >= 1,
        "lengths": len(lengths) == 1,
        "channels": len(channels) == 2 and channels[0] == rows,
        "metadata": shapes["metadata"] == (),
    }
    wrong = [k for k, ok in expected.items() if not ok]
    if wrong or states[0] != actions[0] + lengths[0]:
        raise DatasetError(
            f"{path.name}: array shapes do not fit together (states {states}, observations {observations}, "
            f"actions {actions}, lengths {lengths}, channels {channels}; expected (S, 12) or (S, 0), "
            "(S, d), (A, nu), (E,) and (S, k) with S = A + E)"
        )
