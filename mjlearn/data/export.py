"""Exporting datasets for other tools.

`mbrl`: the replay-buffer file of mbrl-lib (`ReplayBuffer.save` / `load`): an .npz of
- `obs`      (N, d) float32: the observation before each transition (the dataset's `observations`)
- `action`   (N, 4) float32: the actuator commands applied
- `next_obs` (N, d) float32: the observation after it
- `reward`   (N,)   float32: the task's reward after the step (`FlyerTask.get_reward` on the true state)
- `done`     (N,)   bool:    True on the last transition of an episode the task ended (tilt, left the box,
                             physics diverged); False where it was cut by a time limit or the collection
                             length, which is not a terminal state
Transitions never cross an episode boundary, as in mjlearn's own training.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import numpy as np

from mjlearn.data.dataset import Dataset
from mjlearn.errors import ConfigError, DatasetError, UnknownNameError
from mjlearn.fileio import atomic_write

ExportFormat = Literal["mbrl"]
FORMATS: tuple[str, ...] = ("mbrl",)
MBRL_KEYS = ("obs", "action", "next_obs", "reward", "done")
TIME_LIMITS = ("time_limit", None)  # end reasons that are not terminal states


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


def terminal_flags(dataset: Dataset) -> np.ndarray:
    """(N,) True on the last transition of each episode that ended by a task termination."""
    done = np.zeros(dataset.n_transitions, dtype=bool)
    reasons = dataset.meta.end_reasons or (None,) * dataset.n_episodes
    last = np.cumsum(dataset.lengths) - 1
    for episode, reason in enumerate(reasons):
        if reason not in TIME_LIMITS and dataset.lengths[episode] > 0:
            done[last[episode]] = True
    return done


def export_mbrl(dataset: Dataset, path: str | os.PathLike[str], robot: str | None = None) -> Path:
    """Write the dataset as mbrl-lib's replay_buffer.npz (see the module docstring), atomically."""
    if dataset.n_transitions == 0:
        raise DatasetError("the dataset holds no transitions to export")
    obs, action, next_obs = dataset.transitions("observations")
    arrays = {
        "obs": obs.astype(np.float32),
        "action": action.astype(np.float32),
        "next_obs": next_obs.astype(np.float32),
        "reward": task_rewards(dataset, robot),
        "done": terminal_flags(dataset),
    }
    path = Path(path)
    if path.suffix != ".npz":
        raise ConfigError(f"the mbrl replay buffer is an .npz file, got {str(path)!r}")
    with atomic_write(path) as handle:
        np.savez(handle, **arrays)
    return path


def export(dataset: Dataset, fmt: str, path: str | os.PathLike[str], robot: str | None = None) -> Path:
    """Write `dataset` in format `fmt` (one of FORMATS) to `path`."""
    if fmt not in FORMATS:
        raise UnknownNameError("export format", fmt, FORMATS)
    return export_mbrl(dataset, path, robot)


__all__ = ["FORMATS", "MBRL_KEYS", "export", "export_mbrl", "task_rewards", "terminal_flags"]
