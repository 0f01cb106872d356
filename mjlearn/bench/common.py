"""What several benchmarks share: a robot's hover state, and random data near it."""

from __future__ import annotations

import numpy as np

from mjlearn.data import Dataset, DatasetMeta
from mjlearn.robots import Robot


def near_hover(robot: Robot, episodes: int, steps: int, seed: int = 0) -> Dataset:
    """Random states and actions near hover: enough to fit a model whose speed, not skill, is measured."""
    rng = np.random.default_rng(seed)
    states = robot.hover_state + 0.05 * rng.standard_normal((episodes * (steps + 1), 12))
    actions = robot.hover_thrust + robot.param("exploration_sigma") * rng.standard_normal(
        (episodes * steps, 4)
    )
    meta = DatasetMeta.made_on(robot.identity, robot.control_dt)
    return Dataset(states, states.copy(), actions, np.full(episodes, steps), meta)
