"""Datasets and settings shared by the dynamics-model tests."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from mjlearn.data import Dataset, DatasetMeta
from mjlearn.experiments.collect import CollectConfig, collect

# Small model settings: fast fits that still learn the Ionocraft's hover dynamics.
QUICK = {
    "lstsq": {},
    "mlp": {"epochs": 15},
    "ensemble": {"epochs": 15},
    "structured": {"epochs": 15},
    "gp": {"max_points": 400, "hyper_points": 150, "iterations": 30},
}


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Two busy cores: one torch thread trains ~50x faster than two contending ones."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@functools.cache
def flight(
    robot: str = "ionocraft",
    episodes: int = 12,
    steps: int = 150,
    seed: int = 0,
    obs: str = "full",
    sigma: float | None = None,
) -> Dataset:
    """Noisy-PID hover flights (cached per argument set)."""
    config = CollectConfig(
        robot=robot, controller="pid-noise", episodes=episodes, steps=steps, seed=seed, obs=obs, sigma=sigma
    )
    return collect(config)[0]


def synthetic(
    step,
    variables,
    episodes: int = 20,
    steps: int = 50,
    seed: int = 0,
    robot: str = "toy",
    spread: float = 1.0,
) -> Dataset:
    """Episodes of x_{t+1} = step(x_t, u_t) from random starts and random actions."""
    rng = np.random.default_rng(seed)
    states, actions = [], []
    for _ in range(episodes):
        x = spread * rng.standard_normal(len(variables))
        u = rng.standard_normal((steps, 4))
        rows = [x]
        for t in range(steps):
            rows.append(step(rows[-1], u[t]))
        states.append(np.stack(rows))
        actions.append(u)
    states = np.concatenate(states)
    meta = DatasetMeta(robot=robot, variables=tuple(variables), units=("",) * len(variables), control_dt=0.01)
    return Dataset(states, states.copy(), np.concatenate(actions), np.full(episodes, steps), meta)
