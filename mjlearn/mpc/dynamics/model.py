"""A learned one-step model iterated over the horizon for all candidates at once (PETS propagation).

A model with history K sees at each horizon step the window of the K rows before it, shifted along
the horizon: step k's window is the last K rows of (the window before x0, [x0, u0], ..., [x_{k-1},
u_{k-1}]), predicted states included. Without a window (x0 has no past) each candidate's is padded
with its own first row [x0, u0], as the first step of a training episode is (mjlearn.data.history).

A model that predicts whole horizons itself (`HorizonModel`: mjlearn's mlp and ensemble) is asked
once per call for float32 offsets from x0 (mjlearn.models.fused); any other model, and an ensemble's
mean or TS1 propagation or its own variance, is iterated step by step through `predict` in float64.
"""

from __future__ import annotations

from typing import Literal, get_args

import torch

from mjlearn.data.history import pad, shift
from mjlearn.data.meta import NEWTONS
from mjlearn.errors import ConfigError, ModelFileError
from mjlearn.mpc.dynamics.base import HorizonModel, OneStepModel, Prediction, TrajectoryDynamics
from mjlearn.robots.state import ANGLE_NAMES

Propagation = Literal[
    "mean", "ts1", "tsinf"
]  # ensembles: mean prediction, member resampled per step, or fixed
PROPAGATIONS: tuple[str, ...] = get_args(Propagation)


class LearnedDynamics(TrajectoryDynamics):
    """A learned model's one-step `predict`, iterated over the horizon for all candidates at once."""

    def __init__(
        self,
        model: OneStepModel,
        propagation: Propagation | None = None,
        particles: int | None = None,
        variance: bool = False,
        seed: int = 0,
    ):
        """`propagation` defaults to "tsinf" for ensembles, "mean" otherwise; `particles` to n_members.

        `variance`: also return predictive variance (across particles, or the model's own for "mean"),
        for planners that penalise flying where the model is unsure. Raises ConfigError for a
        propagation the model cannot do, ModelFileError for a model trained on actions that are not
        thrusts in newtons (a real log's PWM commands): planners plan thrusts within the MJCF's limits.
        """
        unit = getattr(model, "action_unit", NEWTONS)
        if unit != NEWTONS:
            raise ModelFileError(
                f"MPC plans thrusts in newtons; this {getattr(model, 'name', 'model')} was trained on "
                f"actions in {unit} (imported real data), so it cannot plan: train it on simulated data"
            )
        self.model = model
        self.variables = tuple(model.variables)
        self.device = torch.device(model.device)
        members = int(model.n_members)
        self.propagation = propagation or ("tsinf" if members > 1 else "mean")
        if self.propagation not in PROPAGATIONS:
            raise ConfigError(f"propagation must be one of {PROPAGATIONS}, got {self.propagation!r}")
        if self.propagation != "mean" and members < 2:
            raise ConfigError(
                f"{self.propagation} propagation needs an ensemble, the model has {members} member"
            )
        self.particles = 1 if self.propagation == "mean" else int(particles or members)
        if self.particles < 1:
            raise ConfigError(f"particles must be >= 1, got {particles}")
        self.members, self.variance = members, variance
        self.history = int(model.history)
        self.angles = tuple(i for i, v in enumerate(self.variables) if v in ANGLE_NAMES)
        self._generator = torch.Generator(device=self.device).manual_seed(seed)
        whole = self.propagation == "tsinf" or (members == 1 and not variance)
        self._horizons = isinstance(model, HorizonModel) and whole  # the model predicts whole horizons

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        return _WithHistory(self, window) if self.history else self

    def trajectories(
        self, x0: torch.Tensor, actions: torch.Tensor, window: torch.Tensor | None = None
    ) -> Prediction:
        """As TrajectoryDynamics.trajectories; `window` (K, d + 4): the rows before x0 (see the module
        docstring), for a model with history."""
        n, horizon, _ = actions.shape
        rows = n * self.particles
        x0 = x0.to(self.device, torch.float64)
        actions = actions.to(self.device)
        if self._horizons and rows % self.members == 0:
            window = self._checked(window)
            if self.propagation == "tsinf" and self.particles == self.members:
                # the spread gives particle p of every candidate to member p: every row through every
                # member, rather than P copies of each row sorted into the members' blocks
                offsets = self.model.rollout(x0, actions, window=window, every_member=True)
            else:
                member = self._spread_members(rows) if self.propagation == "tsinf" else None
                repeated = actions.repeat_interleave(self.particles, dim=0) if self.particles > 1 else actions
                offsets = self.model.rollout(x0, repeated, member, window)
            variance = None
            if self.variance and self.particles > 1:
                variance = offsets.view(n, self.particles, horizon, -1).var(dim=1)
            return Prediction(offsets, self.particles, variance, origin=x0, angles=self.angles)
        if self.particles > 1:
            actions = actions.repeat_interleave(self.particles, dim=0)
        x = x0.expand(rows, -1)
        # (T, rows, 4) float64: each step's batch contiguous
        per_step = actions.transpose(0, 1).to(torch.float64, memory_format=torch.contiguous_format)
        context = self._first_window(window, x, per_step[0])
        states = torch.empty((rows, horizon, x.shape[-1]), dtype=torch.float64, device=self.device)
        own_variance = self.variance and self.propagation == "mean"
        variance = torch.empty_like(states) if own_variance else None
        member = self._spread_members(rows) if self.propagation == "tsinf" else None
        given = {} if context is None else {"context": context}  # models without history need not take one
        for t in range(horizon):
            u = per_step[t]
            if own_variance:
                x_next, variance[:, t] = self.model.predict_with_variance(x, u, **given)
            elif self.propagation == "mean":
                x_next = self.model.predict(x, u, **given)
            else:
                chosen = self._members(rows) if self.propagation == "ts1" else member
                x_next = self.model.predict(x, u, chosen, **given)
            if context is not None and t + 1 < horizon:
                context = shift(context, x, u)
                given["context"] = context
            x = x_next
            states[:, t] = x
        if self.variance and self.particles > 1:
            variance = states.view(n, self.particles, horizon, -1).var(dim=1)
        return Prediction(states.sub_(x0), self.particles, variance, origin=x0, angles=self.angles)

    def _first_window(
        self, window: torch.Tensor | None, x: torch.Tensor, u: torch.Tensor
    ) -> torch.Tensor | None:
        """(rows, K, d + 4) window of the first step: the given rows, or each candidate's [x0, u0]."""
        if not self.history:
            return None
        if window is None:
            return pad(x, u, self.history)
        return self._checked(window).expand(x.shape[0], -1, -1)

    def _checked(self, window: torch.Tensor | None) -> torch.Tensor | None:
        """The (K, d + 4) float64 window, or ConfigError for another shape (None passes)."""
        if window is None or not self.history:
            return None
        window = torch.as_tensor(window, device=self.device, dtype=torch.float64)
        expected = (self.history, len(self.variables) + 4)
        if window.shape != expected:
            raise ConfigError(
                f"history window must be (history, observation + action columns) = {expected}, "
                f"got {tuple(window.shape)}"
            )
        return window

    def _members(self, rows: int) -> torch.Tensor:
        """TS1: a random member per row, drawn afresh each step."""
        return torch.randint(self.members, (rows,), generator=self._generator, device=self.device)

    def _spread_members(self, rows: int) -> torch.Tensor:
        """TS-inf: each candidate's particles cycle through the members, so none sees only one of them."""
        return torch.arange(rows, device=self.device) % self.members


class _WithHistory(TrajectoryDynamics):
    """LearnedDynamics bound to the window of rows before x0 (what `with_history` returns)."""

    def __init__(self, dynamics: LearnedDynamics, window: torch.Tensor | None):
        self.dynamics, self.window = dynamics, window
        self.variables, self.device, self.history = dynamics.variables, dynamics.device, dynamics.history

    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        return self.dynamics.trajectories(x0, actions, self.window)

    def with_history(self, window: torch.Tensor | None) -> TrajectoryDynamics:
        return self.dynamics.with_history(window)
