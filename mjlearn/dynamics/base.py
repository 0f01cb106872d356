"""What planners plan through: batched prediction of whole trajectories, from a learned model or physics.

A planner asks `trajectories(x0 (d,), actions (N, T, 4)) -> Prediction` and never learns which kind
of dynamics answered. A learned model enters through `OneStepModel`, the slice of the model
interface that prediction needs, so that neither planners nor dynamics import `mjlearn.models`.

Dynamics with `history` K > 0 also condition on the window of the K (observation, action) rows
before x0 (mjlearn.history); the MPC controller keeps that window and hands planners
`dynamics.with_history(window)`, the same dynamics bound to it, so planners never see a window.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class OneStepModel(Protocol):
    """A fitted one-step model x_{t+1} = f(x_t, u_t), batched over rows (mjlearn.models implement it).

    A model may say the unit of the actions it was trained on as `action_unit`; ModelDynamics plans
    only through models whose actions are thrusts in newtons ("N", assumed when it says nothing).
    """

    variables: tuple[str, ...]  # names of the observation columns it predicts
    device: torch.device  # where its tensors live
    n_members: int  # ensemble members (1 for a single model)
    has_variance: bool  # whether predict_with_variance reports a real (non-zero) variance
    history: int  # K: past (observation, action) rows it conditions on (0: none)

    def predict(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, d) states and (N, 4) actions -> (N, d) next states; `member` picks one member per row;
        `context` is the (N, K, d + 4) history window (None: no past, padded with (x, u))."""
        ...

    def predict_with_variance(
        self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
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
    history: int = 0  # K: past (observation, action) rows the prediction conditions on

    @abstractmethod
    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        """States after each of the T steps of every candidate's actions, from the state x0."""

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        """These dynamics conditioned on the (K, d + 4) window of rows before x0 (None: x0 has no
        past); dynamics without history are returned as they are."""
        return self
