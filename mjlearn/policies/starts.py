"""Where policy training starts its rollouts in the model: like the task's starts, and the data's states.

Half of every draw comes from the task's own initial-state distribution (the perturbation around the
target that each flight starts from), half from the observations of the exploration data (states
the true robot visited, where the model is trustworthy). Task starts need observation variables
that are state variables; for sensor sets (imu) every start comes from the data.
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

    def sample(self, n: int) -> np.ndarray:
        """(n, d) starts: half task starts and half data states where both exist."""
        n_task = 0 if self._columns is None else (n if self._data is None else n // 2)
        parts = (
            [np.stack([self.task.initial_state() for _ in range(n_task)])[:, self._columns]] if n_task else []
        )
        if n - n_task:
            parts.append(self._data[self.rng.integers(0, len(self._data), n - n_task)])
        return np.concatenate(parts, axis=0)
