"""Offset-free prediction: a model's predictions plus an estimate of its constant bias.

A learned model is biased near hover (it believes a slight tilt is level, or a thrust slightly off
hover holds altitude); planning on it, MPC settles where the *model* hovers, a steady position offset.
The disturbance model x_{t+1} = f(x_t, u_t) + d, with d the mean one-step prediction error over the
last `window` control steps, removes it: the planner predicts the drift it has been seeing and
cancels it. The estimate is open loop (each error is the nominal model's, not the corrected one's), so
it converges to a constant bias in `window` steps whatever the controller does.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Sequence

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.mpc.dynamics.base import HorizonModel, OneStepModel, Prediction, TrajectoryDynamics
from mjlearn.mpc.dynamics.model import LearnedDynamics, Propagation
from mjlearn.robots import Robot
from mjlearn.robots.state import ANGLE_NAMES, wrap_angle

WINDOW_TIME_SCALES = 1.0  # the default window, in the robot's time scale 4 sqrt(L / g) (see default_window)


def default_window(robot: Robot) -> int:
    """The robot's offset window in control steps: WINDOW_TIME_SCALES x 4 sqrt(L / g) (the hover
    cost's time scale: Crazyflie 0.29 s = 14 steps, Ionocraft 0.13 s = 128 steps)."""
    seconds = WINDOW_TIME_SCALES * 4.0 * math.sqrt(robot.param("length_scale") / robot.gravity)
    return max(1, round(seconds / robot.control_dt))


class OffsetEstimate:
    """The mean of the last `window` one-step prediction errors (angles wrapped), per variable."""

    def __init__(self, variables: Sequence[str], window: int):
        """Raises ConfigError unless `window` is a whole number of control steps >= 1."""
        if not isinstance(window, int) or isinstance(window, bool) or window < 1:
            raise ConfigError(f"offset window must be a whole number of control steps >= 1, got {window!r}")
        self.variables = tuple(variables)
        self.window = window
        self._angles = np.array([v in ANGLE_NAMES for v in self.variables])
        self.reset()

    def reset(self) -> None:
        """Forget every error (the estimate is zero until the first update)."""
        self._errors: deque[np.ndarray] = deque(maxlen=self.window)
        self._sum = np.zeros(len(self.variables))
        self.value = np.zeros(len(self.variables))  # (d,) the current estimate d

    def update(self, observed: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """Add the error `observed - predicted` of one step; return the new estimate."""
        error = np.asarray(observed, dtype=np.float64) - np.asarray(predicted, dtype=np.float64)
        error[self._angles] = wrap_angle(error[self._angles])
        if not np.all(np.isfinite(error)):  # a diverged prediction says nothing about a constant bias
            return self.value
        if len(self._errors) == self.window:
            self._sum -= self._errors[0]
        self._errors.append(error)
        self._sum += error
        self.value = self._sum / len(self._errors)
        return self.value


class OffsetModel:
    """A one-step model whose every prediction is shifted by an `OffsetEstimate` (the OneStepModel protocol)."""

    def __init__(self, model: OneStepModel, estimate: OffsetEstimate):
        self.model, self.estimate = model, estimate
        self.variables = tuple(model.variables)
        self.device = torch.device(model.device)
        self.n_members = model.n_members
        self.has_variance = model.has_variance
        self.history = model.history
        self._angles = torch.tensor([v in ANGLE_NAMES for v in self.variables], device=self.device)
        self.refresh()

    def refresh(self) -> None:
        """Copy the estimate to the model's device (once per control step, not once per prediction)."""
        self._offset = torch.as_tensor(self.estimate.value, dtype=torch.float64, device=self.device)

    def _shift(self, x: torch.Tensor) -> torch.Tensor:
        shifted = x + self._offset.to(x.dtype)
        return torch.where(self._angles, wrap_angle(shifted), shifted)

    def predict(
        self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None = None, **context
    ) -> torch.Tensor:
        return self._shift(self.model.predict(x, u, member, **context))

    def predict_with_variance(
        self, x: torch.Tensor, u: torch.Tensor, **context
    ) -> tuple[torch.Tensor, torch.Tensor]:
        mean, variance = self.model.predict_with_variance(x, u, **context)
        return self._shift(mean), variance


class OffsetHorizonModel(OffsetModel):
    """An `OffsetModel` of a model that predicts whole horizons (the HorizonModel protocol): the
    offset rides inside its fused rollout, so offset-free MPC keeps the fast path."""

    def rollout(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        member: torch.Tensor | None = None,
        window: torch.Tensor | None = None,
        every_member: bool = False,
    ) -> torch.Tensor:
        return self.model.rollout(x0, actions, member, window, offset=self._offset, every_member=every_member)


class OffsetFreeDynamics(TrajectoryDynamics):
    """`LearnedDynamics` of `model` + d, with d re-estimated from each observed transition.

    The offset enters every step of the recursion, so it feeds back through the model as a real
    disturbance would (a velocity bias also moves the predicted position).
    """

    def __init__(
        self, model: OneStepModel, window: int, propagation: Propagation | None = None, seed: int = 0
    ):
        """`propagation`, `seed`: as for `LearnedDynamics`. Raises ConfigError for a bad window."""
        self.model = model
        self.estimate = OffsetEstimate(model.variables, window)
        shifted = OffsetHorizonModel if isinstance(model, HorizonModel) else OffsetModel
        self.shifted = shifted(model, self.estimate)
        self.dynamics = LearnedDynamics(self.shifted, propagation=propagation, seed=seed)
        self.history = self.dynamics.history
        self.variables = tuple(model.variables)
        self.device = torch.device(model.device)

    @property
    def offset(self) -> np.ndarray:
        """(d,) the current estimate of the model's one-step bias."""
        return self.estimate.value

    def reset(self) -> None:
        self.estimate.reset()
        self.shifted.refresh()

    def observe_transition(
        self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray, context: torch.Tensor | None = None
    ) -> None:
        with torch.inference_mode():
            state = torch.as_tensor(np.asarray(x, dtype=np.float64), device=self.device).unsqueeze(0)
            action = torch.as_tensor(np.asarray(u, dtype=np.float64), device=self.device).unsqueeze(0)
            given = {} if context is None else {"context": context.unsqueeze(0)}
            predicted = self.model.predict(state, action, **given).squeeze(0).double().cpu().numpy()
        self.estimate.update(x_next, predicted)
        self.shifted.refresh()

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        """The same estimate, planning from `window` (see TrajectoryDynamics.with_history)."""
        conditioned = copy.copy(self)
        conditioned.dynamics = self.dynamics.with_history(window)
        return conditioned

    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        return self.dynamics.trajectories(x0, actions)
