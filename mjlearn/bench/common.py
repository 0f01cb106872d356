"""What several benchmarks share: a robot's hover state, and random data near it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mjlearn.data import Dataset, DatasetMeta
from mjlearn.robots import Robot

if TYPE_CHECKING:
    from mjlearn.experiments.config import RunConfig


def near_hover(robot: Robot, episodes: int, steps: int, seed: int = 0) -> Dataset:
    """Random states and actions near hover: enough to fit a model whose speed, not skill, is measured."""
    rng = np.random.default_rng(seed)
    states = robot.hover_state + 0.05 * rng.standard_normal((episodes * (steps + 1), 12))
    actions = robot.hover_thrust + robot.param("exploration_sigma") * rng.standard_normal(
        (episodes * steps, 4)
    )
    meta = DatasetMeta.made_on(robot.identity, robot.control_dt)
    return Dataset(states, states.copy(), actions, np.full(episodes, steps), meta)


def stack_exploration(
    robot_name: str, config: RunConfig, quick: bool, episodes: int | None = None
) -> Dataset:
    """A little of the stack's own exploration data on `robot_name` (the resolved run `config`'s
    controller, episode length and observations; `episodes` of them, default 2, or 4 unless `quick`):
    what the benchmarks fit a model of the stack to."""
    from mjlearn.experiments.collect import CollectConfig, collect

    data, _ = collect(
        CollectConfig(
            robot=robot_name,
            controller=config.explore_controller,
            episodes=episodes or (2 if quick else 4),
            steps=config.explore_steps,
            obs=config.obs,
            seed=0,
        )
    )
    return data
