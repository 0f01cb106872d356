"""Planning through control latency: the actions already on their way act before a candidate's first.

On a robot whose decisions act `delay` control steps later, the next `delay` steps are already decided
(the episode loop's `pending_actions`). A model fitted with `action_delay = delay` predicts each step
from the action acting in it, so `DelayedDynamics` rolls it out through the pending actions first and
then through each candidate's: the predicted states are those after each candidate action, as the
oracle's are (mjlearn.mpc.dynamics.oracle). The controller's history rows and offset estimate see the
acting action of each step too (`acting`), so every window the model is given is built as in training.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np
import torch

from mjlearn.errors import ConfigError, check_steps
from mjlearn.mpc.dynamics.base import Prediction, TrajectoryDynamics


class DelayedDynamics(TrajectoryDynamics):
    """`dynamics` of a model with `action_delay = delay`, rolled out through the pending actions."""

    def __init__(self, dynamics: TrajectoryDynamics, delay: int):
        """Raises ConfigError unless `delay` is a whole number of control steps >= 1."""
        self.dynamics, self.delay = dynamics, check_steps("action delay", delay, lowest=1)
        self.variables, self.device, self.history = dynamics.variables, dynamics.device, dynamics.history
        self._pending: np.ndarray | None = None  # (delay, nu): the actions acting in the next steps

    def observe(self, observation: Mapping[str, np.ndarray]) -> None:
        """Take the pending actions; ConfigError when the observation carries another number of them
        (the robot's control latency is not the model's action delay)."""
        pending = observation.get("pending_actions")
        if pending is None:
            raise ConfigError(
                f"this model was fitted with action_delay {self.delay}: its MPC needs the episode "
                f"loop's pending_actions ({self.delay}, nu) in the observation"
            )
        pending = np.array(pending, dtype=np.float64, ndmin=2)  # (delay, nu), a copy the caller cannot change
        if pending.shape[0] != self.delay:
            raise ConfigError(
                f"the robot has {pending.shape[0]} control step(s) of latency but the model was fitted "
                f"with action_delay {self.delay}: refit it with --model-option action_delay={pending.shape[0]}"
            )
        self._pending = pending
        self.dynamics.observe(observation)

    @property
    def pending(self) -> np.ndarray | None:
        """(delay, 4) the actions that act before a candidate's first, as last observed (None before)."""
        return self._pending

    def acting(self, decided: np.ndarray) -> np.ndarray:
        """The action that acts in this step (the oldest pending one), which the model's rows hold."""
        if self._pending is None:
            raise ConfigError("DelayedDynamics.acting before any observation: call observe first")
        return self._pending[0].copy()

    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        if self._pending is None:
            raise ConfigError("DelayedDynamics.trajectories before any observation: call observe first")
        n = actions.shape[0]
        ahead = torch.as_tensor(self._pending, dtype=actions.dtype, device=actions.device)
        through = torch.cat([ahead.expand(n, -1, -1), actions], dim=1)
        prediction = self.dynamics.trajectories(x0, through)
        variance = None if prediction.variance is None else prediction.variance[:, self.delay :]
        return Prediction(
            prediction.offsets[:, self.delay :],
            prediction.particles,
            variance,
            origin=prediction.origin,
            angles=prediction.angles,
        )

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        conditioned = copy.copy(self)
        conditioned.dynamics = self.dynamics.with_history(window)
        return conditioned

    def reset(self) -> None:
        self._pending = None
        self.dynamics.reset()

    def observe_transition(
        self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, context: torch.Tensor | None = None
    ) -> None:
        self.dynamics.observe_transition(x, u, x_next, context)
