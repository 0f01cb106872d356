"""Exporting datasets for other tools: mbrl-lib's replay buffer, in its 0.2 and 0.1 layouts.

`mbrl` (mbrl-lib 0.2.x, gymnasium's terminated/truncated): the file `ReplayBuffer.save` writes and
`ReplayBuffer.load(DIR)` reads as DIR/replay_buffer.npz, an .npz of
- `obs`      (N, d) float32: the observation before each transition (the dataset's `observations`)
- `action`   (N, nu) float32: the actuator commands applied
- `next_obs` (N, d) float32: the observation after it
- `reward`   (N,)   float32: the task's reward after the step (`FlyerTask.get_reward` on the true state)
- `terminated` (N,) bool:    True on the last transition of an episode the task ended (tilt, left the
                             box, physics diverged: `mjlearn.suite.flyer.TERMINATIONS`)
- `truncated`  (N,) bool:    True on the last transition of every other episode (the time limit, the
                             collection's length, an interruption): the episode stopped, the state is
                             not terminal
- `trajectory_indices` (E, 2) int64: [start, end) rows of each episode, as mbrl-lib's own buffer
                             keeps them when built with `max_trajectory_length`
`mbrl-0.1` (mbrl-lib 0.1.1 to 0.1.5): obs, action, next_obs and reward as above and one `done` (N,)
bool, True where `terminated` is (0.1's load reads `done` and nothing else; 0.2's needs `terminated`).
Transitions never cross an episode boundary, as in mjlearn's own training.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mjlearn.core.fileio import atomic_write
from mjlearn.data.dataset import Dataset
from mjlearn.errors import ConfigError, DatasetError, UnknownNameError

FORMATS: tuple[str, ...] = ("mbrl", "mbrl-0.1")
MBRL_KEYS = ("obs", "action", "next_obs", "reward", "terminated", "truncated", "trajectory_indices")
MBRL_01_KEYS = ("obs", "action", "next_obs", "reward", "done")
MBRL_FILE = "replay_buffer.npz"  # the name mbrl-lib's ReplayBuffer.load(DIR) opens in DIR


def task_rewards(dataset: Dataset, robot: str | None = None, task: str | None = None) -> np.ndarray:
    """(N,) the task's reward after each transition, from the ground-truth states.

    `robot` (name or MJCF path) and `task` default to the dataset's. Raises DatasetError for a dataset
    without ground-truth states, one whose robot cannot be loaded by name (pass `robot`) or that another
    robot flew than `robot`; UnknownNameError for an unknown `robot`.
    """
    from mjlearn import suite

    if dataset.states.shape[-1] == 0:
        raise DatasetError(
            "the dataset holds no ground-truth states (an imported flight log): the task's rewards are "
            "computed from them, so it cannot be exported with rewards"
        )
    given = robot is not None
    robot = robot or dataset.robot
    task = task or dataset.meta.task or "hover"
    try:
        env = suite.load(robot, task)
    except UnknownNameError as error:
        if error.kind != "robot" or given:
            raise
        raise DatasetError(
            f"the dataset's robot {robot!r} is not a shipped robot: pass its MJCF with --robot PATH.xml"
        ) from None
    env.task.robot.identity.check(dataset.meta.robot_identity, "the dataset", DatasetError)
    physics, flyer = env.physics, env.task
    _, _, after = dataset.transitions("states")
    rewards = np.empty(after.shape[0], dtype=np.float32)
    for i, state in enumerate(after):
        physics.set_state12(state)
        rewards[i] = flyer.get_reward(physics)
    return rewards


def episode_ends(dataset: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(N,) terminated and (N,) truncated: on the last transition of each episode, terminated where the
    task ended it (`TERMINATIONS`), truncated where anything else stopped it (an unknown reason too)."""
    from mjlearn.suite.flyer import TERMINATIONS

    terminated = np.zeros(dataset.n_transitions, dtype=bool)
    truncated = np.zeros(dataset.n_transitions, dtype=bool)
    reasons = dataset.meta.end_reasons or (None,) * dataset.n_episodes
    last = np.cumsum(dataset.lengths) - 1
    for episode, reason in enumerate(reasons):
        if dataset.lengths[episode] > 0:
            (terminated if reason in TERMINATIONS else truncated)[last[episode]] = True
    return terminated, truncated


def trajectory_indices(dataset: Dataset) -> np.ndarray:
    """(E', 2) int64 [start, end) transition rows of each episode that has transitions."""
    ends = np.cumsum(dataset.lengths)
    rows = np.stack([ends - dataset.lengths, ends], axis=1).astype(np.int64)
    return rows[dataset.lengths > 0].reshape(-1, 2)


def mbrl_arrays(dataset: Dataset, fmt: str = "mbrl", robot: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of the replay buffer in format `fmt` ("mbrl" or "mbrl-0.1"; see the module docstring).

    Raises DatasetError for a dataset without transitions (and as `task_rewards`).
    """
    if dataset.n_transitions == 0:
        raise DatasetError("the dataset holds no transitions to export")
    obs, action, next_obs = dataset.transitions("observations")
    arrays = {
        "obs": obs.astype(np.float32),
        "action": action.astype(np.float32),
        "next_obs": next_obs.astype(np.float32),
        "reward": task_rewards(dataset, robot),
    }
    terminated, truncated = episode_ends(dataset)
    if fmt == "mbrl-0.1":
        return {**arrays, "done": terminated}
    return {
        **arrays,
        "terminated": terminated,
        "truncated": truncated,
        "trajectory_indices": trajectory_indices(dataset),
    }


def export(dataset: Dataset, fmt: str, path: str | os.PathLike[str], robot: str | None = None) -> Path:
    """Write `dataset` in format `fmt` (one of FORMATS) to the .npz `path`, atomically.

    Raises UnknownNameError for an unknown format, ConfigError for a path that is not an .npz file,
    DatasetError as `mbrl_arrays`.
    """
    if fmt not in FORMATS:
        raise UnknownNameError("export format", fmt, FORMATS)
    path = Path(path)
    if path.suffix != ".npz":
        raise ConfigError(f"the mbrl replay buffer is an .npz file, got {str(path)!r}")
    arrays = mbrl_arrays(dataset, fmt, robot)
    with atomic_write(path) as handle:
        np.savez(handle, **arrays)
    return path


__all__ = [
    "FORMATS",
    "MBRL_01_KEYS",
    "MBRL_FILE",
    "MBRL_KEYS",
    "episode_ends",
    "export",
    "mbrl_arrays",
    "task_rewards",
    "trajectory_indices",
]
