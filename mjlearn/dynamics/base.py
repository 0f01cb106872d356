"""What planners plan through: batched prediction of whole trajectories, from a learned model or physics.

A planner asks `trajectories(x0 (d,), actions (N, T, 4)) -> Prediction` and never learns which kind
of dynamics answered. A learned model enters through `OneStepModel`, the slice of the model
interface that prediction needs, so that neither planners nor dynamics import `mjlearn.models`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch


@runtime_checkable
class OneStepModel(Protocol):
    """A fitted one-step model x_{t+1} = f(x_t, u_t), batched over rows (mjlearn.models implement it)."""

    variables: tuple[str, ...]  # names of the observation columns it predicts
    device: torch.device  # where its tensors live
    n_members: int  # ensemble members (1 for a single model)
    has_variance: bool  # whether predict_with_variance reports a real (non-zero) variance

    def predict(self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None = None) -> torch.Tensor:
        """(N, d) states and (N, 4) actions -> (N, d) next states; `member` picks one member per row."""
        ...

    def predict_with_variance(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean next state and its variance, both (N, d)."""
        ...


@dataclass(frozen=True)
class Prediction:
    """Predicted states of N candidates, each rolled out by `particles` particles."""

    states: (
        torch.Tensor
    )  # (N * particles, T, d) float64, candidate-major (particles of one candidate adjacent)
    particles: int  # particles per candidate (1 unless an ensemble propagates particles)
    variance: torch.Tensor | None  # (N, T, d) predictive variance per candidate, when known


class TrajectoryDynamics(ABC):
    """Batched open-loop prediction of whole trajectories."""

    variables: Sequence[str]  # names of the state columns predicted
    device: torch.device  # where the tensors live

    @abstractmethod
    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        """States after each of the T steps of every candidate's actions, from the state x0."""

    def reset(self) -> None:
        """At each episode start: forget what `observe` learnt (nothing, unless the dynamics adapt)."""
        return

    def observe(self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray) -> None:
        """One flown transition (d,), (4,), (d,), for dynamics that adapt during a flight (an offset
        estimate); the MPC calls it before each decision after the first. Ignored by default."""
        return
