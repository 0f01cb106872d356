"""What planners plan through: batched prediction of whole trajectories, from a learned model or physics.

A planner asks `trajectories(x0 (d,), actions (N, T, nu)) -> Prediction` and never learns which kind
of dynamics answered. A learned model enters through `OneStepModel`, the slice of the model
interface that prediction needs, so that neither planners nor dynamics import `mjlearn.models`.

Dynamics with `history` K > 0 also condition on the window of the K (observation, action) rows
before x0 (mjlearn.data.history); the MPC controller keeps that window and hands planners
`dynamics.with_history(window)`, the same dynamics bound to it, so planners never see a window.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from mjlearn.robots.state import wrap_angle


@runtime_checkable
class OneStepModel(Protocol):
    """A fitted one-step model x_{t+1} = f(x_t, u_t), batched over rows (mjlearn.models implement it).

    A model may say the unit of the actions it was trained on as `action_unit`; LearnedDynamics plans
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
        """(N, d) states and (N, nu) actions -> (N, d) next states; `member` picks one member per row;
        `context` is the (N, K, d + 4) history window (None: no past, padded with (x, u))."""
        ...

    def predict_with_variance(
        self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean next state and its variance, both (N, d)."""
        ...


@runtime_checkable
class HorizonModel(OneStepModel, Protocol):
    """A one-step model that also predicts whole horizons at once, as float32 offsets from x0
    (mjlearn's mlp and ensemble); LearnedDynamics then uses `rollout` instead of iterating `predict`."""

    def rollout(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        member: torch.Tensor | None = None,
        window: torch.Tensor | None = None,
        offset: torch.Tensor | None = None,
        every_member: bool = False,
    ) -> torch.Tensor:
        """(R, T, d) offsets x_t - x0 for (R, T, nu) actions from x0 (d,); `member` (R,) kept per row;
        `offset` (d,) added to every step's predicted change; `every_member`: each row through every
        one of an ensemble's E members instead, (R E, T, d) out with member e's of row r at r E + e."""
        ...


@dataclass(frozen=True)
class Prediction:
    """Predicted states of N candidates, each rolled out by `particles` particles, as offsets from x0.

    Planning in offsets from the current state lets float32 resolve the Ionocraft's 1e-5 m steps;
    `states` adds them back in float64. With the default origin 0 the offsets are the states.
    """

    offsets: torch.Tensor  # (N * particles, T, d) states minus `origin`, rows in candidate order
    # (particles adjacent), in any memory layout (the fused rollout's is step-major: a (T, d, N) view)
    particles: int  # particles per candidate (1 unless an ensemble propagates particles)
    variance: torch.Tensor | None  # (N, T, d) predictive variance per candidate, when known
    origin: torch.Tensor | float = 0.0  # (d,) float64 the offsets are from (the state x0), or 0
    angles: tuple[int, ...] = ()  # angle columns, wrapped into [-pi, pi) in `states`

    @property
    def states(self) -> torch.Tensor:
        """(N * particles, T, d) float64 predicted states."""
        return absolute(self.offsets, self.origin, self.angles)


def absolute(offsets: torch.Tensor, origin: torch.Tensor | float, angles: tuple[int, ...]) -> torch.Tensor:
    """float64 origin + offsets, with the `angles` columns wrapped into [-pi, pi)."""
    states = offsets.to(torch.float64) + origin
    if angles:
        index = _index(angles, states.device)
        states.index_copy_(-1, index, wrap_angle(states.index_select(-1, index)))
    return states


@functools.lru_cache(maxsize=64)
def _index(columns: tuple[int, ...], device: torch.device) -> torch.Tensor:
    return torch.tensor(columns, device=device)


class TrajectoryDynamics(ABC):
    """Batched open-loop prediction of whole trajectories."""

    variables: Sequence[str]  # names of the state columns predicted
    device: torch.device  # where the tensors live
    history: int = 0  # K: past (observation, action) rows the prediction conditions on
    # plans from the simulator's truth (the oracle: MuJoCo's state, the episode's physics), so the
    # controller flying it is handed the whole observation (mjlearn.sim.loop.controller_view)
    privileged: bool = False

    @abstractmethod
    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        """States after each of the T steps of every candidate's actions, from the state x0."""

    def observe(self, observation: Mapping[str, np.ndarray]) -> None:
        """See the episode loop's whole observation before a decision (the controller calls this).

        Learned dynamics need nothing beyond x0; the oracle takes the true MuJoCo state, the episode's
        physics and the actions still on their way to the actuators from it.
        """
        return None

    def acting(self, decided: np.ndarray) -> np.ndarray:
        """The action that acts in this control step, as the model's history rows and one-step errors
        hold it: the one just decided, except on dynamics that plan through a control latency
        (mjlearn.mpc.dynamics.delay), where it was decided steps ago."""
        return decided

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        """These dynamics conditioned on the (K, d + 4) window of rows before x0 (None: x0 has no
        past); dynamics without history are returned as they are."""
        return self

    def reset(self) -> None:
        """At each episode start: forget what `observe_transition` learnt (nothing, unless the dynamics
        adapt)."""
        return

    def observe_transition(
        self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, context: torch.Tensor | None = None
    ) -> None:
        """One flown transition (d,), (4,), (d,) (with the (K, d + 4) history window x had), for
        dynamics that adapt during a flight (an offset estimate); the MPC calls it before each decision
        after the first. Ignored by default."""
        return
