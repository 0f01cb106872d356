"""What every sampling planner shares: its config, scoring of candidates, warm starts.

All N candidates are scored at once: actions are (N, T, nu) tensors, rolled through the trajectory
dynamics in one batch and costed by the objective over the whole horizon; there is no loop over
candidates (only over the T horizon steps, inside the dynamics). A decision's noise is drawn in one
call into a buffer kept between decisions, and correlated along the horizon by one product; the
predicted states are costed as offsets from x0 (float32 from learned models) and made absolute
(float64) only for the chosen candidate. A `guide` (T, nu), a plan some other controller proposes from x0
(the LQR's, `mjlearn.controllers.lqr.LQRController.plan`), takes the place of the last freshly drawn
candidate of the first round, so a sampled plan has to beat it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch

from mjlearn.core.budgets import check_sizes
from mjlearn.errors import ConfigError, check_positive
from mjlearn.mpc.dynamics.base import Prediction, TrajectoryDynamics, absolute
from mjlearn.mpc.planners.noise import Gaussian
from mjlearn.robots import Robot
from mjlearn.suite.objectives import Objective


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the sampling planners (each reads the fields it needs)."""

    samples: int = 1000  # N: candidate action sequences per iteration
    horizon: int = 10  # T: control steps predicted per candidate
    sigma: float = 0.01  # sigma_u: std of the random thrusts around the mean, newtons per actuator
    iterations: int = 1  # refinement rounds (cem, mppi), each of `samples` candidates
    elites: int = 50  # cem: best candidates the next sampling distribution is fitted to
    temperature: float = 0.1  # mppi: softmax temperature, as a fraction of the candidates' cost spread
    smoothing: float = 0.0  # cem: weight of the old mean and std when refitting (0: the elites alone)
    min_sigma_fraction: float = 0.05  # cem: floor of the refitted std, as a fraction of sigma
    correlation: float = 0.0  # random/cem/mppi: step-to-step correlation of the noise (0: white)
    warm_start: bool = True  # random/cem/mppi: reuse the last plan, shifted one step
    variance_weight: float = 0.0  # cost per unit of predicted variance (summed over steps and variables)
    noise_beta: float = 2.0  # icem: exponent beta of the colored noise's power spectrum 1/f^beta (0: white)
    population_decay: float = 1.25  # icem: gamma; iteration i samples max(N / gamma^i, 2 x elites)
    keep_elites: float = 0.3  # icem: fraction xi of the elites kept between iterations and decisions
    seed: int = 0  # seeds the planner's random numbers (reseeded on reset)

    def __post_init__(self) -> None:
        for name in ("samples", "horizon", "iterations", "elites"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"planner {name} must be an integer >= 1, got {value!r}")
        check_positive("planner sigma", self.sigma)
        check_positive("planner temperature", self.temperature)
        check_positive("planner variance_weight", self.variance_weight, allow_zero=True)
        check_positive("planner noise_beta", self.noise_beta, allow_zero=True)
        if not (isinstance(self.population_decay, (int, float)) and 1.0 <= self.population_decay < math.inf):
            raise ConfigError(
                f"planner population_decay must be a finite number >= 1, got {self.population_decay!r}"
            )
        if not (isinstance(self.keep_elites, (int, float)) and 0.0 <= self.keep_elites <= 1.0):
            raise ConfigError(f"planner keep_elites must lie in [0, 1], got {self.keep_elites!r}")
        for name in ("smoothing", "min_sigma_fraction", "correlation"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise ConfigError(f"planner {name} must lie in [0, 1), got {value!r}")
        if self.elites > self.samples:
            raise ConfigError(f"planner elites ({self.elites}) cannot exceed samples ({self.samples})")
        check_sizes(self, "planner")


@dataclass(frozen=True)
class Plan:
    """The chosen action sequence and what the dynamics predicted for it."""

    actions: torch.Tensor  # (T, nu) float64 thrusts; actions[0] is applied now
    states: torch.Tensor  # (T, d) float64 predicted states after each step (mean over particles)
    cost: float  # its objective value; inf when no candidate had a finite cost

    @property
    def finite(self) -> bool:
        return math.isfinite(self.cost)


@dataclass(frozen=True)
class CandidateStates:
    """(N, T, d) predicted states of scored candidates, made absolute (float64) only where indexed, and
    averaged over a candidate's particles only there (the mean of all N x P rows is ~2 % of an
    ensemble's decision, for the one candidate a planner keeps)."""

    offsets: torch.Tensor  # (N * particles, T, d) from `origin`, a candidate's particles adjacent
    origin: torch.Tensor | float  # what the offsets are from (0: they are the states)
    angles: tuple[int, ...]  # angle columns, wrapped
    particles: int = 1

    @property
    def shape(self) -> torch.Size:
        rows, *rest = self.offsets.shape
        return torch.Size([rows // self.particles, *rest])

    def __getitem__(self, index) -> torch.Tensor:
        """The states `index` picks, as of an (N, T, d) tensor: only the candidates an index of the
        first axis picks are averaged and made absolute (any other index takes them all first)."""
        if isinstance(index, tuple) or index is Ellipsis:
            return self[:][index]
        offsets = self.offsets
        if self.particles > 1:
            offsets = offsets.unflatten(0, (-1, self.particles))[index].mean(dim=-3)
        else:
            offsets = offsets[index]
        return absolute(offsets, self.origin, self.angles)


class Planner(ABC):
    """Chooses an action sequence from the state x0 by sampling candidates through the dynamics."""

    guides = True  # whether `plan` scores a guide (a proposed (T, nu) sequence) among its candidates

    def __init__(self, robot: Robot, config: PlannerConfig):
        self.robot, self.config = robot, config
        self.nu = robot.nu  # actuators: the last axis of every action tensor
        self.hover = torch.tensor(robot.hover_thrust, dtype=torch.float64)
        self.low = torch.tensor(robot.ctrl_low, dtype=torch.float64)
        self.high = torch.tensor(robot.ctrl_high, dtype=torch.float64)
        # (nu,) sigma_u per actuator: newtons for rotors, scaled for other actuators (Robot.command_scale)
        self.sigma = config.sigma * torch.tensor(robot.command_scale, dtype=torch.float64)
        self.generator = torch.Generator()
        self._white: dict[tuple[int, ...], Gaussian] = {}  # noise buffers by shape
        self._filters: dict[int, torch.Tensor] = {}  # AR(1) matrices by horizon
        # the planner's own hover, sigma and bounds as rows of each shape asked for (`_operand`)
        # (held here, so that no other tensor can take one of their ids while the planner lives)
        self.low32 = _inward(self.low, up=True)
        self.high32 = _inward(self.high, up=False)
        self._own = {id(t): t for t in (self.hover, self.sigma, self.low, self.high, self.low32, self.high32)}
        self._rows: dict[tuple, torch.Tensor] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the last plan and reseed, at each episode start."""
        self.generator.manual_seed(self.config.seed)
        self.last: torch.Tensor | None = None
        self.candidates_scored = 0  # candidate sequences rolled through the dynamics since the reset

    @abstractmethod
    def plan(
        self,
        dynamics: TrajectoryDynamics,
        objective: Objective,
        x0: torch.Tensor,
        guide: torch.Tensor | None = None,
    ) -> Plan:
        """The best action sequence found from x0 (d,) for this objective, `guide` (T, nu) among the
        candidates when given (planners whose `guides` is False refuse one)."""

    # -- shared pieces ---------------------------------------------------------------------------
    def noise(self, *shape: int) -> torch.Tensor:
        """Unit Gaussian noise (*shape, nu), float32; along a horizon axis, AR(1) with the configured
        correlation, so a perturbation lasts long enough (a tilt held for a while) to move the robot
        somewhere.

        Drawn in one call into a buffer that the next call of the same shape reuses: use it (or a
        copy) before drawing again.
        """
        key = (*shape, self.nu)
        if key not in self._white:
            self._white[key] = Gaussian(math.prod(key))
        white = self._white[key].draw(self.generator).view(key)  # torch.randn's numbers (planners.noise)
        return white if len(shape) < 2 else self.correlated(white)

    def correlated(self, white: torch.Tensor) -> torch.Tensor:
        """White unit noise (..., T, nu) made AR(1) along its horizon with the configured correlation
        (`white` itself when that is 0): `noise` does it to its draw, lockstep flights to K draws at once."""
        c = self.config.correlation
        if c == 0.0:
            return white
        horizon = white.shape[-2]
        return torch.mm(white.reshape(-1, horizon * self.nu), self._filter(horizon, c)).view(white.shape)

    def _filter(self, horizon: int, c: float) -> torch.Tensor:
        """(nu T, nu T) float32 matrix F with (w F)_t = c (w F)_{t-1} + sqrt(1 - c^2) w_t, (w F)_0 = w_0,
        for a row w of T steps x nu actuators: the AR(1) lower-triangular L over the steps, as
        kron(L', I_nu), so that the filter is one product over (N, nu T) rows (a batched (T, T) product
        per candidate costs ~3x more)."""
        if horizon not in self._filters:
            t = torch.arange(horizon, dtype=torch.float64)
            lag = t[:, None] - t[None, :]
            gain = torch.full((horizon,), (1.0 - c * c) ** 0.5, dtype=torch.float64)
            gain[0] = 1.0
            steps = torch.where(lag >= 0, c ** lag.clamp(min=0) * gain, torch.zeros_like(lag))
            kron = torch.kron(steps.T.contiguous(), torch.eye(self.nu, dtype=torch.float64))
            self._filters[horizon] = kron.to(torch.float32)
        return self._filters[horizon]

    def sample(self, mean: torch.Tensor, sigma: torch.Tensor | float, *shape: int) -> torch.Tensor:
        """Candidates (*shape, nu) float32: mean + sigma x noise(*shape), clamped to the actuator range,
        in place (a learned model reads its actions in float32 anyway; a plan is float64 again)."""
        noise = self.noise(*shape)
        return self.clamp(noise.mul_(self._operand(sigma, noise)).add_(self._operand(mean, noise)), out=True)

    def with_guide(self, samples: torch.Tensor, guide: torch.Tensor | None) -> torch.Tensor:
        """`samples` (n, T, nu) with the guide, clamped, in place of the last one (unchanged without).

        Raises ConfigError for a guide that is not (T, nu).
        """
        if guide is None:
            return samples
        if tuple(guide.shape) != tuple(samples.shape[1:]):
            raise ConfigError(
                f"a planner's guide must be a ({samples.shape[1]}, {self.nu}) action sequence, got {tuple(guide.shape)}"
            )
        samples[-1] = self.clamp(guide.to(samples.dtype))
        return samples

    def clamp(self, actions: torch.Tensor, out: bool = False) -> torch.Tensor:
        """Thrusts inside the actuator range, as the task would apply them (`out`: in place); float32
        ones to float32 bounds rounded inside the range, so that they stay inside it as float64."""
        low, high = (self.low, self.high) if actions.dtype == torch.float64 else (self.low32, self.high32)
        low, high = self._operand(low, actions), self._operand(high, actions)
        return torch.clamp(actions, low, high, out=actions if out else None)

    def _operand(self, value: torch.Tensor | float, rows: torch.Tensor) -> torch.Tensor:
        """`value` as one row of `rows` in their dtype (`_per_row`); the planner's own hover, sigma and
        bounds, fixed at construction, are tiled once per shape (tiling costs ~7 us a call, twice a
        decision)."""
        if self._own.get(id(value)) is not value:  # another tensor, or one reassigned since
            return _per_row(value, rows)
        key = (id(value), tuple(rows.shape[-2:]) if rows.dim() > 2 else (), rows.dtype)
        if key not in self._rows:
            self._rows[key] = _per_row(value, rows)
        return self._rows[key]

    def nominal(self) -> torch.Tensor:
        """(T, nu) the last plan shifted one step (its last action repeated), or hover throughout."""
        horizon = self.config.horizon
        if self.last is None or not self.config.warm_start:
            return self.hover.expand(horizon, self.nu).clone()
        return torch.cat([self.last[1:], self.last[-1:]], dim=0)

    def score(
        self, dynamics: TrajectoryDynamics, objective: Objective, x0: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, CandidateStates]:
        """(N,) float64 costs (inf where not finite) and the (N, T, d) predicted states of the candidates."""
        return self.costed(dynamics.trajectories(x0, actions), objective, actions)

    def costed(
        self, prediction: Prediction, objective: Objective, actions: torch.Tensor
    ) -> tuple[torch.Tensor, CandidateStates]:
        """`score` of candidates whose prediction is made (lockstep flights predict K flights' at once)."""
        self.candidates_scored += actions.shape[0]
        particles, offsets = prediction.particles, prediction.offsets
        moves = actions.to(offsets.device)  # sampling stays on the CPU; a model may not
        cost = objective.relative_cost(prediction.origin, offsets, moves, particles)
        if self.config.variance_weight > 0 and prediction.variance is not None:
            cost = cost + self.config.variance_weight * prediction.variance.sum(dim=(1, 2))
        cost = cost.cpu()
        cost = torch.nan_to_num(cost, nan=math.inf, posinf=math.inf, neginf=math.inf)  # inf where not finite
        return cost, CandidateStates(offsets, prediction.origin, prediction.angles, particles)

    def choose(
        self, actions: torch.Tensor, cost: torch.Tensor, states: torch.Tensor | CandidateStates
    ) -> Plan:
        """The lowest-cost candidate, remembered for the next warm start; `states` (N, T, d) as a
        tensor or as `score` returns them."""
        best = int(torch.argmin(cost))
        plan = Plan(actions[best].to(torch.float64, copy=True), states[best].clone(), float(cost[best]))
        self.last = plan.actions if plan.finite else None
        return plan


def _inward(bound: torch.Tensor, up: bool) -> torch.Tensor:
    """float64 bounds as float32 ones inside them (float32 candidates clamped to them stay in range)."""
    rounded = bound.to(torch.float32)
    outside = rounded.double() < bound if up else rounded.double() > bound
    step = torch.full_like(rounded, math.inf if up else -math.inf)
    return torch.where(outside, torch.nextafter(rounded, step), rounded)


def _per_row(value: torch.Tensor | float, rows: torch.Tensor) -> torch.Tensor:
    """`value` broadcast to one row of `rows` (..., T, 4), contiguous, in their dtype: an elementwise op
    over (N, T, 4) with a (4,) operand runs a loop of 4 per (candidate, step), ~3x slower than with a
    (T, 4) one."""
    value = torch.as_tensor(value, dtype=rows.dtype)
    if rows.dim() < 3:
        return value
    return value.expand(rows.shape[-2:]).contiguous()
