"""Where policy training starts its rollouts in the model: like the task's starts, and the data's states.

Half of every draw comes from the task's own initial-state distribution (the perturbation around the
target that each flight starts from), half from the observations of the exploration data (states
the true robot visited, where the model is trustworthy). Task starts need observation variables
that are state variables; for sensor sets (imu) every start comes from the data. On a tracking task
(`tracking`) `sample_along` places each start at a random time of the reference instead: its position
moved from the hover target (or the reference's start, for a task start) to the reference's point then,
and `reference` gives the (H + 1, 3) points a policy and its labelling MPC see from there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjlearn import suite
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES


class StartSampler:
    """Draws (n, d) start observations; seeded, so training is reproducible."""

    def __init__(
        self, robot: Robot, task: str, variables: Sequence[str], data: Dataset | None, seed: int = 0
    ):
        """Raises ConfigError when there is nothing to start from (no data and a sensor observation set)."""
        if task not in suite.TASKS:
            raise UnknownNameError("task", task, suite.TASKS)
        self.variables = tuple(variables)
        self.rng = np.random.default_rng(seed)
        self.task = suite.TASKS[task](robot, random=seed)
        self.control_dt, self.seconds = robot.control_dt, float(robot.param("episode_seconds"))
        observed = all(v in STATE_NAMES for v in self.variables)
        self._columns = np.array([STATE_NAMES.index(v) for v in self.variables]) if observed else None
        self._data = None
        if data is not None and data.n_transitions:
            if tuple(data.variables) != self.variables:
                raise ConfigError(
                    f"start states: the data has observations {list(data.variables)}, the policy "
                    f"{list(self.variables)}"
                )
            self._data = np.asarray(data.observations, dtype=np.float64)
        if self._columns is None and self._data is None:
            raise ConfigError(
                f"a policy on observations {list(self.variables)} (not all state variables) needs "
                f"exploration data to start its training rollouts from"
            )

    @property
    def tracking(self) -> bool:
        """Whether the task has a reference to track (the track task)."""
        return getattr(self.task, "reference", None) is not None

    def sample(self, n: int) -> np.ndarray:
        """(n, d) starts: half task starts and half data states where both exist."""
        return self._sample(n)[0]

    def _sample(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, d) starts and (n, 3) the point each was drawn around (the task's start or the target)."""
        n_task = 0 if self._columns is None else (n if self._data is None else n // 2)
        parts = (
            [np.stack([self.task.initial_state() for _ in range(n_task)])[:, self._columns]] if n_task else []
        )
        around = [np.tile(self._task_origin(), (n_task, 1))] if n_task else []
        if n - n_task:
            parts.append(self._data[self.rng.integers(0, len(self._data), n - n_task)])
            around.append(np.tile(self.task.target, (n - n_task, 1)))
        return np.concatenate(parts, axis=0), np.concatenate(around, axis=0)

    def _task_origin(self) -> np.ndarray:
        """Where the task's own starts are drawn around: a tracking task's reference start, else the target."""
        return self.task.reference.position(0.0) if self.tracking else np.asarray(self.task.target)

    def sample_along(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, d) starts placed along a tracking task's reference and (n,) the times of the reference
        they start at, uniform over an episode. Raises ConfigError for a task without a reference, or
        observations without the position (x, y, z)."""
        if not self.tracking or not {"x", "y", "z"} <= set(self.variables):
            raise ConfigError(
                f"starts along a reference need a tracking task and x, y, z in the observations "
                f"({list(self.variables)})"
            )
        x, around = self._sample(n)
        times = self.rng.uniform(0.0, self.seconds, n)
        columns = [self.variables.index(v) for v in ("x", "y", "z")]
        x[:, columns] += self.task.reference.position(times) - around
        return x, times

    def reference(self, times: np.ndarray) -> np.ndarray:
        """(n, H + 1, 3) the tracking task's reference now and at the next H control steps from each of
        `times` (what the observation's `reference` holds there)."""
        steps = self.control_dt * np.arange(self.task.points + 1)
        return self.task.reference.position(np.asarray(times, dtype=float)[:, None] + steps)
