"""History windows: the K previous observations and actions a model with `history=K` sees.

A model with history predicts x_{t+1} from x_t, u_t and a *window* of the K rows before them,
[x_s, u_s] for s = t - K .. t - 1, oldest first: a tensor (N, K, d + 4) (d observation columns, then
the 4 actions). Windows never cross an episode boundary: the first K steps of an episode have fewer
than K predecessors, and their window is padded by repeating the episode's first row (x_0, u_0).
At the very first step the window is K copies of (x_0, u_0) itself, so `pad(x, u, k)` is the window
of a step with no past. Everything that feeds a history model (training data, evaluation, k-step
rollouts, the MPC controller and its planning horizon) builds windows here, by this one rule.
"""

from __future__ import annotations

import numpy as np
import torch

from mjlearn.data import Dataset
from mjlearn.errors import ConfigError


def check_history(value) -> int:
    """The history length K as an int; ConfigError unless a whole number >= 0."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ConfigError(f"history must be a whole number >= 0 (past steps a model sees), got {value!r}")
    return value


def episode_windows(observations: np.ndarray, actions: np.ndarray, k: int) -> np.ndarray:
    """(T, k, d + nu) window of every step of one episode: (T + 1, d) observations, (T, nu) actions."""
    steps = actions.shape[0]
    rows = np.concatenate([observations[:steps], actions], axis=1)  # [x_s, u_s], s = 0 .. T - 1
    index = np.arange(steps)[:, None] + np.arange(-k, 0)[None, :]  # s = t - k .. t - 1
    return rows[np.clip(index, 0, None)].reshape(steps, k, rows.shape[1])


def window_at(observations: np.ndarray, actions: np.ndarray, t: int, k: int) -> np.ndarray:
    """(k, d + nu) window of step t of one episode (padded with its first row where t < k)."""
    if k == 0:
        return np.zeros((0, observations.shape[1] + actions.shape[1]))
    if actions.shape[0] == 0:
        raise ConfigError("an episode without actions has no window")
    return episode_windows(observations[: t + 2], actions[: t + 1], k)[t]


def dataset_windows(data: Dataset, k: int, source: str = "observations") -> np.ndarray:
    """(n_transitions, k, d + nu) windows, in the order of `Dataset.transitions` (episode by episode)."""
    width = getattr(data, source).shape[1] + data.actions.shape[1]
    parts = []
    for e in range(data.n_episodes):
        states, observations, actions = data.episode(e)
        parts.append(episode_windows(observations if source == "observations" else states, actions, k))
    return np.concatenate(parts) if parts else np.zeros((0, k, width))


def rows(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """(N, d), (N, nu) -> (N, d + nu) window rows [x, u], in x's dtype."""
    return torch.cat([x, u.to(x.dtype)], dim=-1)


def pad(x: torch.Tensor, u: torch.Tensor, k: int) -> torch.Tensor:
    """(N, k, d + nu): the window of a step with no past, k copies of (x, u) (see the module docstring)."""
    return rows(x, u).unsqueeze(1).expand(-1, k, -1).contiguous()


def shift(window: torch.Tensor, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The next step's window: the oldest row dropped, [x, u] (this step's) appended."""
    return torch.cat([window[:, 1:], rows(x, u).to(window.dtype).unsqueeze(1)], dim=1)
