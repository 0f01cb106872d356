"""Objectives J for MPC (section IV.C): predicted trajectories -> one cost per candidate.

An objective maps predicted states (N, T, d) over named variables and actions (N, T, nu) to costs (N,),
summed over the whole horizon (eq. 17), plus an optional terminal cost on the last predicted state
(`with_terminal`: a quadratic form such as an LQR's cost-to-go, what the state is worth after the horizon). It is built from terms; each term takes the offsets of some
variables from their references (position from the target, angles wrapped, thrusts from hover), a
vector norm of them raised to a power, and adds (min) or subtracts (max) it, weighted. Offsets are taken
in float64 from absolute states, so positions are measured from the target without float32 spacing
problems (the Ionocraft moves ~1e-5 m per control step); planners pass states as offsets from the
current state x0 instead (`relative_cost`), and then (x0 - reference) is taken once in float64 and the
float32 offsets ride on it.

An objective may follow a time-varying position target (`follow`): an (H + 1, 3) array of the world
positions the reference holds now and at the next H control steps, which the MPC controller sets
before each plan from the observation's `reference`; predicted step t (1..T) is then measured from
row t (the last row held beyond H), and the hover references are the special case of no target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from mjlearn.errors import ConfigError, UnknownNameError, check_positive
from mjlearn.robots import Robot
from mjlearn.robots.state import ANGLE_NAMES, STATE_NAMES, wrap_angle

Sense = Literal["min", "max"]
FlyOutVariant = Literal["a", "b", "c"]


def action_names(n: int) -> tuple[str, ...]:
    """The action columns of an objective on a robot with `n` actuators: u1 .. un, in actuator order
    (offsets are taken from hover)."""
    return tuple(f"u{i}" for i in range(1, n + 1))


ACTION_NAMES = action_names(4)  # a four-actuator robot's
POSITION_NAMES = ("x", "y", "z")
VELOCITY_NAMES = ("vx", "vy", "vz")
_INVERSE_EPS = 1e-9  # keeps an inverse norm finite at zero offset


@dataclass(frozen=True)
class Term:
    """One summand of an objective: weight * ||offsets of `names`||_norm ** power, per predicted step."""

    sense: Sense  # "min" adds the term to the cost, "max" subtracts it
    names: tuple[str, ...]  # state and/or action variables (ACTION_NAMES) the norm runs over
    weight: float = 1.0  # scale of the term (>= 0)
    norm: int = 2  # 1: sum of absolute offsets; 2: Euclidean norm
    power: float = 2.0  # exponent of the norm: 2 quadratic (eq. 18), 1 the norm itself, -1 its inverse

    def __post_init__(self) -> None:
        if self.sense not in ("min", "max"):
            raise ConfigError(f"objective term sense must be 'min' or 'max', got {self.sense!r}")
        if not self.names:
            raise ConfigError("objective term needs at least one variable name")
        check_positive(f"weight of term on {','.join(self.names)}", self.weight, allow_zero=True)
        if self.norm not in (1, 2):
            raise ConfigError(f"objective term norm must be 1 or 2, got {self.norm!r}")
        if self.power == 0 or not math.isfinite(self.power):
            raise ConfigError(f"objective term power must be finite and non-zero, got {self.power!r}")


class Objective:
    """A sum of terms over the horizon: callable (states (N,T,d), actions (N,T,nu)) -> cost (N,)."""

    def __init__(
        self,
        terms: Iterable[Term],
        variables: Sequence[str],
        references: Mapping[str, float] | None = None,
        name: str = "custom",
        terminal: np.ndarray | None = None,
        actions: Sequence[str] = ACTION_NAMES,
    ):
        """`references`: value each variable's offset is taken from (default 0; see `references_for`).
        `actions`: the action columns' names, one per actuator (`action_names`).

        `terminal`: (d, d) symmetric matrix P adding e_T' P e_T for the last predicted step's state
        offsets e_T, with the x-y offsets in the heading frame (rotated by -yaw) when x, y and yaw are
        variables, as an LQR designed at yaw 0 measures them. Raises ConfigError for a matrix of
        the wrong shape, not symmetric or not finite.
        """
        self.terms = tuple(t for t in terms if t.weight > 0)
        self.variables = tuple(variables)
        self.name = name
        self.actions = tuple(actions)
        columns = self.variables + self.actions
        missing = sorted({n for t in self.terms for n in t.names if n not in columns})
        if missing:
            raise ConfigError(
                f"objective {name!r} uses variables {missing} that the observation set lacks: "
                f"expected names among {list(self.variables)} or the actions {list(self.actions)}"
            )
        references = dict(references or {})
        self._reference = torch.tensor([float(references.get(n, 0.0)) for n in columns], dtype=torch.float64)
        used = {n for t in self.terms for n in t.names}
        self._angles = torch.tensor(  # angles no term uses need no wrapping
            [i for i, n in enumerate(columns) if n in ANGLE_NAMES and n in used], dtype=torch.long
        )
        quadratic = [t for t in self.terms if t.sense == "min" and t.norm == 2 and t.power == 2]
        self._quadratic = torch.zeros(len(columns), dtype=torch.float64)  # all quadratic terms: one matmul
        for term in quadratic:
            for n in term.names:
                self._quadratic[columns.index(n)] += term.weight
        self._others = [t for t in self.terms if t not in quadratic]
        self._index = [torch.tensor([columns.index(n) for n in t.names]) for t in self._others]
        angles = self._angles.tolist()  # indexed by a slice (a view, no gather) when they are adjacent
        adjacent = bool(angles) and angles == list(range(angles[0], angles[-1] + 1))
        self._angle_index = (slice(angles[0], angles[-1] + 1) if adjacent else angles) if angles else None
        self._angle_list = angles
        d = len(self.variables)  # the state columns' references and weights, as floats for `_start`
        self._state_reference, self._state_weights = (
            self._reference[:d].tolist(),
            self._quadratic[:d].tolist(),
        )
        self._tiled: dict[tuple, torch.Tensor] = {}  # weights and references repeated over a horizon
        self._references = references
        self.terminal = None if terminal is None else self._check_terminal(terminal)
        heading = all(n in self.variables for n in ("x", "y", "yaw"))
        self._heading = [self.variables.index(n) for n in ("x", "y", "yaw")] if heading else None
        followed = POSITION_NAMES + VELOCITY_NAMES
        self._followed = [(i, followed.index(n)) for i, n in enumerate(columns) if n in followed]
        self.target: np.ndarray | None = None  # (H + 1, 3) a time-varying position target (`follow`)
        self._target_rows: np.ndarray | None = None  # (H + 1, 6) its positions and body velocities

    def follow(self, points: np.ndarray | None, step_s: float | None = None, yaw: float = 0.0) -> None:
        """Measure positions from a time-varying target from now on: (H + 1, 3) world positions now and
        at the next H control steps (None: the fixed references again). With `step_s` (the points'
        spacing, s) velocities are measured from the target's too (central differences, into the body
        frame of a robot at `yaw`): a robot on the reference moves with it. Raises ConfigError for
        another shape or values not finite."""
        if points is None:
            self.target = self._target_rows = None
            return
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2 or not np.all(np.isfinite(points)):
            raise ConfigError(
                f"objective {self.name!r}: a target must be a finite (H + 1, 3) array of positions with "
                f"H >= 1, got shape {points.shape}"
            )
        velocity = np.zeros_like(points)
        if step_s is not None:
            check_positive("the target's step", step_s)
            c, s = math.cos(yaw), math.sin(yaw)
            world = np.gradient(points, step_s, axis=0)
            velocity = np.stack(
                [c * world[:, 0] + s * world[:, 1], c * world[:, 1] - s * world[:, 0], world[:, 2]], -1
            )
        self.target, self._target_rows = points, np.concatenate([points, velocity], axis=1)

    def _shift(self, first: int, horizon: int) -> np.ndarray | None:
        """(horizon, d + 4) what the target adds to the fixed references at steps first.., or None."""
        if self._target_rows is None or not self._followed:
            return None
        rows = self._target_rows[np.minimum(np.arange(first, first + horizon), len(self.target) - 1)]
        shift = np.zeros((horizon, len(self._reference)))
        for column, axis in self._followed:
            shift[:, column] = rows[:, axis] - self._reference[column].item()
        return shift

    def _reference_rows(self, first: int, horizon: int, device) -> torch.Tensor:
        """(d + 4,) the fixed references, or (horizon, d + 4) with the target's positions."""
        reference = self._reference.to(device)
        shift = self._shift(first, horizon)
        return reference if shift is None else reference + torch.from_numpy(shift).to(device)

    def _check_terminal(self, matrix) -> torch.Tensor:
        matrix = np.asarray(matrix, dtype=np.float64)
        d = len(self.variables)
        if matrix.shape != (d, d) or not np.all(np.isfinite(matrix)):
            raise ConfigError(
                f"terminal cost must be a finite ({d}, {d}) matrix over {list(self.variables)}, "
                f"got shape {matrix.shape}"
            )
        if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=1e-12 * np.abs(matrix).max()):
            raise ConfigError("terminal cost matrix must be symmetric")
        return torch.as_tensor(matrix)

    def with_terminal(self, matrix: np.ndarray) -> Objective:
        """This objective plus the terminal cost e_T' `matrix` e_T (see __init__)."""
        return Objective(
            self.terms, self.variables, self._references, self.name, terminal=matrix, actions=self.actions
        )

    def terminal_cost(self, states: torch.Tensor, step: int | None = None) -> torch.Tensor:
        """(N,) the terminal cost of each candidate's last predicted state (zeros without one), which is
        predicted step `step` (default: the states' length) when following a target."""
        last = states[:, -1:]
        if self.terminal is None:
            return torch.zeros(last.shape[0], dtype=torch.float64, device=last.device)
        zeros = torch.zeros(*last.shape[:2], len(self.actions), dtype=last.dtype, device=last.device)
        offsets = self.offsets(last, zeros, first=states.shape[1] if step is None else step)
        error = offsets[:, 0, : len(self.variables)]
        if self._heading is not None:
            x, y, yaw = self._heading
            c, s = torch.cos(last[:, 0, yaw].double()), torch.sin(last[:, 0, yaw].double())
            ex, ey = error[:, x].clone(), error[:, y].clone()
            error[:, x], error[:, y] = c * ex + s * ey, -s * ex + c * ey
        return ((error @ self.terminal.to(error.device)) * error).sum(-1)

    def __repr__(self) -> str:
        return f"Objective({self.name!r}, terms={list(self.terms)})"

    def offsets(self, states: torch.Tensor, actions: torch.Tensor, first: int = 1) -> torch.Tensor:
        """(N, T, d + nu) float64 offsets of every state and action column from its reference; the
        states are predicted steps first.. (1: the state after the first action)."""
        values = torch.cat([states.to(torch.float64), actions.to(torch.float64)], dim=-1)
        return self._wrapped(values.sub_(self._reference_rows(first, values.shape[-2], values.device)))

    def relative_offsets(
        self, origin: torch.Tensor | float, offsets: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """`offsets` but for states given as `origin` (d,) plus (N, T, d) offsets, in the offsets' dtype."""
        reference = self._reference_rows(1, offsets.shape[-2], offsets.device)
        d = len(self.variables)
        origin = torch.as_tensor(origin, dtype=torch.float64, device=offsets.device)
        start = torch.cat([origin - reference[..., :d], -reference[..., d:]], -1)  # float64: exact
        values = torch.cat([offsets, actions.to(offsets.dtype)], dim=-1)
        return self._wrapped(values.add_(start.to(offsets.dtype)))

    def _wrapped(self, offsets: torch.Tensor) -> torch.Tensor:
        if not len(self._angles):
            return offsets
        angles = self._angles.to(offsets.device)
        return offsets.index_copy_(-1, angles, wrap_angle(offsets.index_select(-1, angles)))

    def per_step(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(N, T) cost of each predicted step."""
        self._check(states, actions)
        return self._cost(self.offsets(states, actions))

    def relative_cost(
        self,
        origin: torch.Tensor | float,
        offsets: torch.Tensor,
        actions: torch.Tensor,
        particles: int = 1,
    ) -> torch.Tensor:
        """(N,) float64 cost of each candidate whose states are `origin` (d,) + `offsets`, summed over
        the horizon, plus the terminal cost of the last state: `offsets` (N * particles, T, d), rows in
        candidate order (a candidate's particles adjacent) and in any memory layout (the fused rollout's
        is step-major), in their own dtype (float32 suffices: see the module docstring); `actions` (N, T,
        4), one row per candidate. A candidate's cost is the mean over its particles.
        """
        self._check(offsets, actions)
        cost = self._relative_steps(origin, offsets, actions, particles)
        if self.terminal is None:
            return cost
        last = torch.as_tensor(origin, dtype=torch.float64, device=offsets.device) + offsets[:, -1:].double()
        terminal = self.terminal_cost(last, step=offsets.shape[1])
        return cost + (terminal.view(-1, particles).mean(dim=1) if particles > 1 else terminal)

    def _relative_steps(
        self, origin: torch.Tensor | float, offsets: torch.Tensor, actions: torch.Tensor, particles: int
    ) -> torch.Tensor:
        """(N,) float64 per-step cost summed over the horizon (`relative_cost` without the terminal)."""
        if self._others:  # general terms may mix state and action columns: cost the rows whole
            moves = actions.repeat_interleave(particles, dim=0) if particles > 1 else actions
            cost = self._cost(self.relative_offsets(origin, offsets, moves)).sum(-1)
            return (cost.view(-1, particles).mean(dim=1) if particles > 1 else cost).to(torch.float64)
        rows, horizon, d = offsets.shape
        start, still = self._start(origin, horizon)
        angles = self._angle_index
        # cost of a step = sum w (s + e)^2 with s = x0 - reference: staying at x0 costs sum w s^2
        # (float64, once), and the candidates differ by sum w e^2 + 2 w s e: one square of the offsets
        # and two products over them, which float32 holds to its own precision however small e is
        weights = self._repeated("quadratic", 0, d, horizon, offsets)
        steps = _steps_by_rows(offsets)  # (T d, R): one view for both products
        twice = torch.tensor(start, dtype=torch.float64).mul_(2.0).to(offsets.device, offsets.dtype)
        linear = torch.mul(weights.view(horizon, d), twice)  # twice: (d,), or (T, d) with a target
        start = start[0] if isinstance(start[0], list) else start  # the angles' start: the same each step
        state = linear.view(-1) @ steps
        state += weights @ steps.square()
        at_angles = [start[i] for i in self._angle_list]
        leaving = _leaving(offsets[..., angles], sum(abs(v) for v in at_angles)) if at_angles else None
        if leaving is not None:
            # for the rows whose angles may leave [-pi, pi): the cost of (s + e) wrapped instead of s + e
            shift = torch.tensor(at_angles, dtype=offsets.dtype, device=offsets.device)
            by_step = offsets.permute(1, 2, 0)[:, angles].index_select(2, leaving)  # (T, c, L)
            wrapped = _wrapping(by_step.add_(shift[:, None])).permute(2, 0, 1)
            correction = _over_horizon(wrapped, weights.view(horizon, d)[:, angles].reshape(-1))
            state.index_add_(0, leaving, correction)
        if particles > 1:
            state = state.view(-1, particles).mean(dim=1)
        if actions.stride(1) == 0:  # one action held over the horizon (Algorithm 1): cost it once
            # (a pass over the stride-0 horizon is ~7x slower than over contiguous actions)
            end = d + len(self.actions)
            moves = torch.sub(actions[:, 0], self._repeated("reference", d, end, 1, actions)).square_()
            effort = horizon * (moves @ self._repeated("quadratic", d, end, 1, moves))
        else:
            end = d + len(self.actions)
            hover = self._repeated("reference", d, end, horizon, actions).view(horizon, -1)
            moves = torch.sub(actions, hover).square_()
            effort = _over_horizon(moves, self._repeated("quadratic", d, end, horizon, moves))
        return effort.double().add_(state).add_(still)

    def _start(self, origin: torch.Tensor | float, horizon: int) -> tuple[list, float]:
        """s = x0 - reference over the state columns (angles wrapped) and T sum w s^2, the cost of staying
        at x0: float64, as Python floats (a dozen numbers, cheaper in Python than in a dozen torch calls);
        with a target, s per predicted step (T lists) and the sum over them."""
        d = len(self.variables)
        x0 = origin.tolist() if isinstance(origin, torch.Tensor) else np.asarray(origin, dtype=float).tolist()
        x0 = x0 if isinstance(x0, list) else [x0] * d  # a scalar origin: every column's
        if len(x0) != d:
            raise ConfigError(
                f"objective {self.name!r}: the states' origin must be ({d},) or a scalar, got {len(x0)}"
            )
        start = [x - r for x, r in zip(x0, self._state_reference)]
        for i in self._angle_list:
            start[i] = wrap_angle(start[i])
        shift = self._shift(1, horizon)
        if shift is None:
            return start, horizon * sum(w * v * v for w, v in zip(self._state_weights, start))
        steps = np.asarray(start) - shift[:, :d]  # s_t = x0 - target_t on the position columns
        return steps.tolist(), float(np.sum(np.square(steps) @ np.asarray(self._state_weights)))

    def _repeated(
        self,
        vector: Literal["quadratic", "reference"],
        start: int,
        stop: int,
        horizon: int,
        like: torch.Tensor,
    ) -> torch.Tensor:
        """(T (stop - start),) columns start:stop of the quadratic weights or the references, repeated
        over the horizon in `like`'s dtype (kept: both are fixed per objective)."""
        key = (vector, start, stop, horizon, like.dtype, like.device)
        if key not in self._tiled:
            values = self._quadratic if vector == "quadratic" else self._reference
            self._tiled[key] = values[start:stop].repeat(horizon).to(like.device, like.dtype)
        return self._tiled[key]

    def _check(self, states: torch.Tensor, actions: torch.Tensor) -> None:
        if states.shape[-1] != len(self.variables) or actions.shape[-1] != len(self.actions):
            raise ConfigError(
                f"objective {self.name!r} expects states (N, T, {len(self.variables)}) and actions "
                f"(N, T, {len(self.actions)}), got {tuple(states.shape)} and {tuple(actions.shape)}"
            )

    def _cost(self, offsets: torch.Tensor) -> torch.Tensor:
        """(N, T) cost of each step from the (N, T, d + nu) offsets from the references."""
        cost = offsets.square() @ self._quadratic.to(offsets.device, offsets.dtype)
        for term, index in zip(self._others, self._index):
            part = offsets[..., index.to(offsets.device)]
            size = part.abs().sum(-1) if term.norm == 1 else part.square().sum(-1).sqrt()
            value = (size + _INVERSE_EPS).pow(term.power) if term.power < 0 else size.pow(term.power)
            cost = cost + (term.weight if term.sense == "min" else -term.weight) * value
        return cost

    def __call__(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(N,) cost of each candidate: the per-step cost summed over the horizon, plus the terminal cost."""
        cost = self.per_step(states, actions).sum(-1)
        return cost if self.terminal is None else cost + self.terminal_cost(states)

    @classmethod
    def from_terms(
        cls,
        terms: Iterable[Term | tuple],
        variables: Sequence[str],
        references: Mapping[str, float] | None = None,
        name: str = "custom",
    ) -> Objective:
        """From Terms or tuples (sense, names, weight[, norm[, power]]); names "x" or ("x", "y")."""
        built = []
        for term in terms:
            if not isinstance(term, Term):
                sense, names, *rest = term
                names = (names,) if isinstance(names, str) else tuple(names)
                term = Term(sense, names, *(float(v) if i == 0 else v for i, v in enumerate(rest)))
            built.append(term)
        return cls(built, variables, references, name)

    @classmethod
    def from_spec(
        cls,
        spec: str,
        variables: Sequence[str],
        references: Mapping[str, float] | None = None,
        actions: Sequence[str] = ACTION_NAMES,
    ) -> Objective:
        """From a spec string: terms "sense:names[:weight[:norm[:power]]]" joined by commas.

        Names inside a term are joined by "+", e.g. "min:z:10,max:x+y:1:2:1" (hold altitude, fly out).
        """
        terms = []
        for part in filter(None, (p.strip() for p in spec.split(","))):
            fields = part.split(":")
            if len(fields) < 2 or len(fields) > 5:
                raise ConfigError(
                    f"objective term {part!r} must read sense:names[:weight[:norm[:power]]], "
                    f"e.g. 'min:z:10' or 'max:x+y:1:2:1'"
                )
            try:
                numbers = [float(fields[2]) if len(fields) > 2 else 1.0]
                numbers += [int(fields[3])] if len(fields) > 3 else []
                numbers += [float(fields[4])] if len(fields) > 4 else []
            except ValueError:
                raise ConfigError(
                    f"objective term {part!r}: weight, norm and power must be numbers"
                ) from None
            terms.append(Term(fields[0], tuple(fields[1].split("+")), *numbers))
        if not terms:
            raise ConfigError(f"objective spec {spec!r} holds no terms")
        return cls(terms, variables, references, name=spec, actions=actions)


def _leaving(offsets: torch.Tensor, start_reach: float) -> torch.Tensor | None:
    """The rows whose angles start + offset may lie outside [-pi, pi), so that wrapping changes their
    cost; None when no row's may (near hover none does, and the wrap's correction, ~6 elementwise
    passes over the angles, is skipped).

    Bounded by sum |s| (`start_reach`, NaN for a NaN start) + max |e| (the correction is exact, so a
    loose bound costs time, never a wrong cost): one pass of `abs` and `amax` over all rows, where
    their min and max over a strided view of candidate-major offsets (an ensemble's) took 4x longer;
    only when that reaches pi, each row's own bound from the same magnitudes, so that the correction
    runs over the few rows that turn far (over every row it was ~3 % of the shooting planner's
    decision at 5000 x 20, where a few candidates spin)."""
    magnitude = offsets.abs()
    if float(magnitude.amax()) + start_reach < math.pi:
        return None
    reach = magnitude.amax(dim=(1, 2)) + start_reach
    return torch.nonzero(~(reach < math.pi)).flatten()  # NaN offsets: wrap, as before


def _wrapping(angles: torch.Tensor) -> torch.Tensor:
    """wrap(x)^2 - x^2 for angles x: what wrapping into [-pi, pi) changes of their squares; exactly 0
    for |x| < pi (x - 2 pi k with k = round(x / 2 pi) = 0), so unwrapped angles are costed as they were."""
    shift = torch.round(angles * (0.5 / math.pi)).mul_(2.0 * math.pi)
    return torch.sub(shift, angles, alpha=2.0).mul_(shift)  # (x - shift)^2 - x^2


def _over_horizon(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """(N,) sum over steps and columns of (N, T, c) `values` times (T c,) `weights`, as one product."""
    return weights @ _steps_by_rows(values)


def _steps_by_rows(values: torch.Tensor) -> torch.Tensor:
    """(T c, N) view of (N, T, c) values stored step by step (a (T, c, N) buffer's view) or candidate by
    candidate (contiguous): a (T c,) vector times it sums each candidate's steps and columns."""
    rows = values.shape[0]
    by_step = values.permute(1, 2, 0)
    if by_step.is_contiguous():
        return by_step.view(-1, rows)
    return values.reshape(rows, -1).t()


# -- robot-scaled weights ------------------------------------------------------------------------


@dataclass(frozen=True)
class HoverWeights:
    """Weights of the hover objective, per squared unit, relative to position in metres (weight 1)."""

    angle: float  # roll and pitch (and yaw when the robot can turn it), per rad^2
    velocity: float  # body velocity, per (m/s)^2
    rate: float  # roll and pitch rates, per (rad/s)^2
    yaw_rate: float  # yaw rate, per (rad/s)^2; 0 for robots without yaw authority
    effort: float  # thrust offsets from hover, per N^2


def hover_weights(robot: Robot) -> HoverWeights:
    """Weights scaled to the robot from its size L (length_scale) and its hover thrust.

    An angle of 1 rad costs like a position error of 2 L; a velocity costs like the distance it covers
    in tau = 4 sqrt(L / g) (the robot's falling time scale: small robots must react faster); a rate
    like the angle it turns in tau / 3, a yaw rate like the yaw it turns in a second; a thrust offset
    of one hover thrust like 0.1 L, a tiebreak. For the Crazyflie this gives angles 0.01, |v|^2 0.08,
    rates 9e-5; for the Ionocraft 4e-4, 0.016 and 7e-7: the weights a first study found to fly.
    """
    length = robot.param("length_scale")
    tau = 4.0 * math.sqrt(length / robot.gravity)
    angle = (2.0 * length) ** 2
    return HoverWeights(
        angle=angle,
        velocity=tau**2,
        rate=angle * (tau / 3.0) ** 2,
        yaw_rate=angle if robot.has_yaw_authority else 0.0,
        effort=(0.1 * length / float(robot.hover_thrust.mean())) ** 2,
    )


def references_for(robot: Robot, target: Sequence[float] | None = None) -> dict[str, float]:
    """Offsets are from the target position (default: the robot's hover point) and from hover thrust."""
    target = tuple(robot.hover_position) if target is None else tuple(float(v) for v in target)
    if len(target) != 3:
        raise ConfigError(f"target must be a 3-vector (x, y, z) in metres, got {target!r}")
    references = dict(zip(POSITION_NAMES, target))
    references.update(zip(action_names(robot.nu), (float(u) for u in robot.hover_thrust), strict=True))
    return references


def _is_action(name: str) -> bool:
    """Whether `name` is an action column (u1, u2, ...: `action_names`)."""
    return name[:1] == "u" and name[1:].isdigit() and name[1:2] != "0"


def _controllable_angles(robot: Robot) -> tuple[str, ...]:
    return ANGLE_NAMES if robot.has_yaw_authority else ANGLE_NAMES[:2]  # yaw drifts freely otherwise


def _observed(names: Iterable[str], variables: Sequence[str], weight: float) -> list[Term]:
    """A min term on those of `names` that are observed (or actions); none if none are."""
    names = tuple(n for n in names if n in variables or _is_action(n))
    return [Term("min", names, weight)] if names and weight > 0 else []


def _stabilising_terms(robot: Robot, weights: HoverWeights, variables: Sequence[str]) -> list[Term]:
    """Attitude, velocity, rate and effort terms of the hover cost, on whichever variables are observed."""
    return [
        *_observed(_controllable_angles(robot), variables, weights.angle),
        *_observed(("vx", "vy", "vz"), variables, weights.velocity),
        *_observed(("wx", "wy"), variables, weights.rate),
        *_observed(("wz",), variables, weights.yaw_rate),
        *_observed(action_names(robot.nu), variables, weights.effort),
    ]


def _hover(robot: Robot, variables: Sequence[str], target=None, **weights: float) -> Objective:
    """Eq. (18) ||p - target||^2 plus robot-scaled attitude, velocity, rate and effort terms.

    Built over whichever of these variables the observation set holds (an IMU-only set gets level flight).
    """
    chosen = HoverWeights(**{**hover_weights(robot).__dict__, **weights})
    terms = [*_observed(POSITION_NAMES, variables, 1.0), *_stabilising_terms(robot, chosen, variables)]
    return Objective(terms, variables, references_for(robot, target), "hover", actions=action_names(robot.nu))


def _paper(robot: Robot, variables: Sequence[str], target=None, angle: float = 1.0) -> Objective:
    """Eq. (18) plus the angles, as in section IV.C (kept for comparison; too weak at short horizons)."""
    terms = [
        *_observed(POSITION_NAMES, variables, 1.0),
        *_observed(_controllable_angles(robot), variables, angle),
    ]
    return Objective(terms, variables, references_for(robot, target), "paper", actions=action_names(robot.nu))


def _fly_out(
    robot: Robot,
    variables: Sequence[str],
    target=None,
    variant: FlyOutVariant = "a",
    norm: int = 2,
    outward: float | None = None,
    rest: float = 1.0,
    height: float = 1.0,
) -> Objective:
    """Fly outward in x-y at the target height: section V's variants, plus the hover cost's stabiliser.

    a: maximise ||(x, y)||; b: minimise 1 / ||(x, y)|| plus ||rest||; c: maximise ||(x, y)|| plus
    1 / ||rest||, where rest is every other observed state variable (z from the target height). Each
    variant adds (z - height)^2 and the hover objective's attitude, velocity and rate terms, so the
    robot holds altitude and stays level while it moves out. `outward` weights the x-y term (default:
    one robot length per metre flown out, i.e. length_scale), `rest` the rest term.
    """
    if variant not in ("a", "b", "c"):
        raise ConfigError(f"fly-out variant must be 'a', 'b' or 'c', got {variant!r}")
    outward = robot.param("length_scale") if outward is None else outward
    planar = ("x", "y")
    others = tuple(n for n in variables if n not in planar and (n != "yaw" or robot.has_yaw_authority))
    terms = {
        "a": [Term("max", planar, outward, norm, 1.0)],
        "b": [Term("min", planar, outward, norm, -1.0), Term("min", others, rest, norm, 1.0)],
        "c": [Term("max", planar, outward, norm, 1.0), Term("max", others, rest, norm, -1.0)],
    }[variant]
    terms.append(Term("min", ("z",), height))
    terms += _stabilising_terms(robot, hover_weights(robot), variables)
    name = f"fly-out-{variant}{norm}"
    return Objective(terms, variables, references_for(robot, target), name, actions=action_names(robot.nu))


# the track and disturb tasks are costed as hover: a tracking target joins at run time (Objective.follow)
HOVER_COSTED = ("hover", "track", "disturb")
OBJECTIVES: dict[str, Callable[..., Objective]] = {
    **{name: _hover for name in HOVER_COSTED},
    "paper": _paper,
    "fly-out": _fly_out,
}


def register_objective(name: str, factory: Callable[..., Objective]) -> None:
    """Add an objective factory(robot, variables, target=None, **kwargs) -> Objective."""
    OBJECTIVES[name] = factory


def make_objective(
    name: str, robot: Robot, variables: Sequence[str] | None, target: Sequence[float] | None = None, **kwargs
) -> Objective:
    """A registered objective for `robot` over `variables` (None: the 12-state, as the oracle predicts);
    a name holding ':' is read as a spec string."""
    variables = STATE_NAMES if variables is None else tuple(variables)
    if ":" in name:
        return Objective.from_spec(name, variables, references_for(robot, target), action_names(robot.nu))
    if name not in OBJECTIVES:
        raise UnknownNameError("objective", name, OBJECTIVES)
    try:
        return OBJECTIVES[name](robot, variables, target, **kwargs)
    except TypeError as error:
        raise ConfigError(f"objective {name!r}: {error}") from None
