"""Lockstep MPC: the decisions of K flights that share robot, model class and planner, in one batched
planner call per control step.

Each flight keeps its own MPCController: its planner's random stream and warm start, its history
window, offset estimate, pending actions, guide and objective (terminal cost, a tracking task's
target) are the flight's own. `LockstepMPC.act` prepares each flight's decision
(`MPCController.prepare`), plans all of them at once and hands each its plan (`MPCController.finish`).
The plan is batched at two levels:

- the planner: `random`, `shooting` and `mppi` draw each flight's noise from that flight's own
  generator (the numbers its planner alone would draw: `noise.draw_rows`), then sample, clamp, weigh
  and choose over (K, N, T, 4) tensors; other planners (cem, icem) plan flight by flight;
- the dynamics: the fitted MLPs of the K flights (mjlearn.models.fused's path; offset-free and through
  the control latency included) are stacked as the members of one folded network, flight k's N
  candidates a block through its own model from its own x0, offset and window: K x N rows in one
  rollout. Any other dynamics (the oracle, least squares, an ensemble) predict flight by flight.

Each flight's candidates are costed by its own objective. A flight's plan is what it would be alone to
float32 rounding (the stacked products round differently from one flight's), so each flight is
deterministic given its seeds whatever else shares the batch (tests/test_lockstep.py).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.models.fused import FoldedNetwork, FusedRollout
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import DelayedDynamics, LearnedDynamics, OffsetFreeDynamics, Prediction
from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners import MPPIPlanner, Plan, Planner, RandomPlanner, ShootingPlanner
from mjlearn.mpc.planners.base import CandidateStates
from mjlearn.mpc.planners.noise import draw_rows
from mjlearn.suite.objectives import Objective


def stack_networks(networks: Sequence[FoldedNetwork]) -> FoldedNetwork:
    """K folded single networks (E = 1) of one architecture as the K members of one: member k is
    network k, so a rollout of K blocks sends block k through it.

    Raises ConfigError for an ensemble among them or networks of different shapes."""
    head = networks[0]
    if head.members != 1 or any(_architecture(net) != _architecture(head) for net in networks):
        raise ConfigError(
            "lockstep stacks single networks of one architecture (same inputs, layers, history)"
        )
    return dataclasses.replace(
        head,
        first=torch.stack([net.first for net in networks]),
        moving=torch.cat([net.moving for net in networks]),
        hidden=tuple(torch.stack(layer) for layer in zip(*(net.hidden for net in networks))),
        last=torch.stack([net.last for net in networks]),
        members=len(networks),
    )


@dataclass(frozen=True)
class _FusedFlight:
    """What a flight's dynamics add to its fitted network's rollout: the offset and the pending actions."""

    network: FoldedNetwork
    offset: torch.Tensor | None  # (d,) offset-free MPC's estimate
    pending: np.ndarray | None  # (delay, 4) the actions acting before a candidate's first
    angles: tuple[int, ...]
    device: torch.device


def _fused_flight(dynamics: TrajectoryDynamics) -> _FusedFlight | None:
    """The fused rollout a flight's dynamics make, or None for dynamics that make none (the oracle, a
    model iterated step by step, an ensemble)."""
    pending = None
    if isinstance(dynamics, DelayedDynamics):
        pending, dynamics = dynamics.pending, dynamics.dynamics
    offset = None
    if isinstance(dynamics, OffsetFreeDynamics):
        offset = torch.as_tensor(dynamics.offset, dtype=torch.float64)
        inner, model = dynamics.dynamics, dynamics.model
    elif isinstance(dynamics, LearnedDynamics):
        inner, model = dynamics, dynamics.model
    else:
        return None
    folded = getattr(model, "folded", None)
    if folded is None or model.n_members != 1 or inner.propagation != "mean" or inner.variance:
        return None
    return _FusedFlight(folded(), offset, pending, inner.angles, inner.device)


class LockstepDynamics:
    """K flights' candidates through their own dynamics, in one rollout where all make a fused one."""

    def __init__(self, by_member: bool | None = None):
        """`by_member`: the stacked networks' blocks one after another (`torch.mm` each) rather than in
        one `torch.bmm` per layer; None: one after another on a CPU (at K = 32 x N = 50 the Ionocraft's
        decisions took 0.7-0.9x the time of one bmm a layer), in one call on a GPU."""
        self.by_member = by_member
        self._rollouts: dict[tuple[int, ...], tuple[tuple[FoldedNetwork, ...], FusedRollout]] = {}

    def trajectories(
        self,
        dynamics: Sequence[TrajectoryDynamics],
        windows: Sequence[torch.Tensor | None],
        x0: Sequence[torch.Tensor],
        actions: torch.Tensor,
    ) -> list[Prediction]:
        """Flight k's prediction of its (N, T, nu) candidates `actions[k]` from `x0[k]` (d,), with the
        history window `windows[k]`, as `dynamics[k].with_history(windows[k]).trajectories` gives it."""
        flights = [_fused_flight(d) for d in dynamics]
        if len(flights) > 1 and _stackable(flights, windows):
            return self._fused(flights, windows, x0, actions)
        return [d.with_history(w).trajectories(x, a) for d, w, x, a in zip(dynamics, windows, x0, actions)]

    def _rollout(self, flights: list[_FusedFlight]) -> FusedRollout:
        networks = tuple(f.network for f in flights)
        key = tuple(id(net) for net in networks)
        if key not in self._rollouts:  # a flight that ends changes the stack: keep a few
            if len(self._rollouts) >= 4:
                self._rollouts.pop(next(iter(self._rollouts)))
            self._rollouts[key] = (networks, FusedRollout(stack_networks(networks), by_member=self.by_member))
        return self._rollouts[key][1]  # the networks kept with it: their ids stay theirs

    def _fused(
        self,
        flights: list[_FusedFlight],
        windows: Sequence[torch.Tensor | None],
        x0: Sequence[torch.Tensor],
        actions: torch.Tensor,
    ) -> list[Prediction]:
        k, n, horizon, _ = actions.shape
        device = flights[0].device
        x = torch.stack(list(x0)).to(device, torch.float64)
        moves, ahead = actions, 0
        if flights[0].pending is not None:  # through the actions on their way first (DelayedDynamics)
            pending = torch.as_tensor(np.stack([f.pending for f in flights]), dtype=actions.dtype)
            ahead = pending.shape[1]
            moves = torch.cat([pending[:, None].expand(k, n, -1, -1), actions], dim=2)
        window = None if windows[0] is None else torch.stack(list(windows)).to(device, torch.float64)
        offset = None if flights[0].offset is None else torch.stack([f.offset for f in flights]).to(device)
        rows = moves.reshape(k * n, ahead + horizon, -1).to(device)
        out = self._rollout(flights).run(x, rows, window, blocks=k, offset=offset)
        out = out.view(k, n, ahead + horizon, -1)[:, :, ahead:]
        return [Prediction(out[i], 1, None, origin=x[i], angles=f.angles) for i, f in enumerate(flights)]


def _stackable(flights: list[_FusedFlight | None], windows: Sequence[torch.Tensor | None]) -> bool:
    """Whether every flight makes a fused rollout of one architecture, alike in what rides on it."""
    if not all(flights):
        return False
    head = flights[0]
    for flight, window in zip(flights, windows):
        alike = (
            (flight.offset is None) == (head.offset is None)
            and (flight.pending is None) == (head.pending is None)
            and (flight.pending is None or flight.pending.shape == head.pending.shape)
            and (window is None) == (windows[0] is None)
            and flight.device == head.device
            and _architecture(flight.network) == _architecture(head.network)
        )
        if not alike:
            return False
    return True


def _architecture(net: FoldedNetwork) -> tuple:
    """What networks must share to be stacked (`stack_networks`)."""
    shapes = tuple(w.shape for w in (net.first, net.moving, *net.hidden, net.last))
    return (net.members, net.history, net.width, shapes, tuple(net.angles.tolist()))


@dataclass
class _Decisions:
    """K flights' decisions of one control step, planned together."""

    planners: list[Planner]
    dynamics: list[TrajectoryDynamics]
    windows: list[torch.Tensor | None]
    objectives: list[Objective]
    x0: list[torch.Tensor]
    guides: list[torch.Tensor | None]
    batch: LockstepDynamics

    @property
    def head(self) -> Planner:
        return self.planners[0]

    def sample(self, mean: torch.Tensor, n: int, horizon: int | None) -> torch.Tensor:
        """(K, n, [T,] 4) float32 candidates mean + sigma x noise, clamped, flight k's noise from its own
        planner's generator (`Planner.sample` of each, to float32 rounding); `mean` broadcasts."""
        head, k, nu = self.head, len(self.planners), self.head.hover.numel()
        shape = (n, nu) if horizon is None else (n, horizon, nu)
        white = draw_rows([p.generator for p in self.planners], math.prod(shape))
        if white is None:  # a size torch draws another way: each planner draws its own
            noise = torch.stack([p.noise(*shape[:-1]) for p in self.planners])
        elif horizon is None:
            noise = white.view(k, *shape)
        else:
            noise = head.correlated(white.view(k * n, horizon, nu)).view(k, *shape)
        noise.mul_(head.sigma.float()).add_(mean.float())
        return torch.clamp_(noise, head.low32, head.high32)

    def score(self, actions: torch.Tensor) -> tuple[torch.Tensor, list[CandidateStates]]:
        """(K, n) float64 costs of the candidates (K, n, T, 4), each flight's by its own objective, and
        each flight's predicted states (`Planner.score` of each)."""
        predictions = self.batch.trajectories(self.dynamics, self.windows, self.x0, actions)
        scored = [
            planner.costed(prediction, objective, moves)
            for planner, prediction, objective, moves in zip(
                self.planners, predictions, self.objectives, actions
            )
        ]
        return torch.stack([cost for cost, _ in scored]), [states for _, states in scored]


def _random(decisions: _Decisions) -> list[Plan]:
    """RandomPlanner.plan of every flight at once."""
    config = decisions.head.config
    actions = decisions.sample(decisions.head.hover, config.samples, config.horizon)
    for planner, flight, guide in zip(decisions.planners, actions, decisions.guides):
        planner.with_guide(flight, guide)
        if planner.last is not None and config.warm_start:
            flight[0] = planner.nominal()
    cost, states = decisions.score(actions)
    return [p.choose(a, c, s) for p, a, c, s in zip(decisions.planners, actions, cost, states)]


def _shooting(decisions: _Decisions) -> list[Plan]:
    """ShootingPlanner.plan of every flight at once."""
    if any(guide is not None for guide in decisions.guides):
        raise ConfigError("the shooting planner holds one action over the horizon and takes no guide")
    config = decisions.head.config
    held = decisions.sample(decisions.head.hover, config.samples, None)
    actions = held.unsqueeze(2).expand(-1, -1, config.horizon, -1)
    cost, states = decisions.score(actions)
    return [p.choose(a, c, s) for p, a, c, s in zip(decisions.planners, actions, cost, states)]


def _mppi(decisions: _Decisions) -> list[Plan]:
    """MPPIPlanner.plan of every flight at once; a flight none of whose candidates had a finite cost
    keeps its fallback plan, as alone, and its mean no longer moves."""
    planners, config = decisions.planners, decisions.head.config
    n, horizon, d = config.samples, config.horizon, len(decisions.dynamics[0].variables)
    mean = torch.stack([planner.nominal() for planner in planners])  # (K, T, 4) float64
    fallback: list[Plan | None] = [None] * len(planners)
    for iteration in range(config.iterations):
        actions = decisions.sample(mean[:, None], n, horizon)
        actions[:, 0] = mean
        if iteration == 0:
            for planner, flight, guide in zip(planners, actions, decisions.guides):
                planner.with_guide(flight, guide)
        cost, _ = decisions.score(actions)
        finite = torch.isfinite(cost)
        for k in torch.nonzero(~finite.any(dim=1)).flatten().tolist():
            if fallback[k] is None:
                nan = torch.full((1, horizon, d), math.nan)
                fallback[k] = planners[k].choose(actions[k, :1], cost[k, :1], nan)
        low = torch.where(finite, cost, math.inf).amin(dim=1, keepdim=True)
        spread = (
            torch.where(finite, cost, 0.0).sum(dim=1, keepdim=True) / finite.sum(dim=1, keepdim=True) - low
        )
        scale = torch.where(spread > 0, config.temperature * spread, torch.ones_like(spread))
        weights = torch.softmax(-(cost - low) / scale, dim=1)
        moved = torch.einsum("kn,kntj->ktj", weights.to(actions.dtype), actions).double()
        mean = torch.where(finite.any(dim=1)[:, None, None], moved, mean)
    cost, states = decisions.score(mean.unsqueeze(1))
    return [
        plan if plan is not None else planner.choose(mean[k : k + 1], cost[k], states[k])
        for k, (planner, plan) in enumerate(zip(planners, fallback))
    ]


BATCHED = {RandomPlanner: _random, ShootingPlanner: _shooting, MPPIPlanner: _mppi}


def _alike(planners: Sequence[Planner]) -> bool:
    """One planner class and config (seeds aside) on one robot's actuators: one batched plan."""
    head = planners[0]
    unseeded = dataclasses.replace(head.config, seed=0)
    return all(
        type(p) is type(head)
        and dataclasses.replace(p.config, seed=0) == unseeded
        and all(
            torch.equal(a, b)
            for a, b in ((p.hover, head.hover), (p.sigma, head.sigma), (p.low, head.low), (p.high, head.high))
        )
        for p in planners
    )


def plan_lockstep(decisions: _Decisions, alike: bool) -> list[Plan]:
    """Every flight's plan: batched for `alike` planners (`_alike`) of a batched class, else flight by
    flight."""
    planners = decisions.planners
    batched = BATCHED.get(type(planners[0]))
    if batched is not None and len(planners) > 1 and alike:
        return batched(decisions)
    return [
        planner.plan(dynamics.with_history(window), objective, x0, guide)
        for planner, dynamics, window, objective, x0, guide in zip(
            planners,
            decisions.dynamics,
            decisions.windows,
            decisions.objectives,
            decisions.x0,
            decisions.guides,
        )
    ]


class LockstepMPC:
    """The MPC controllers of K flights, deciding together (the batch controller of
    mjlearn.sim.lockstep.run_lockstep). Each decision's latency (`MPCController.latencies_ms`) is its
    share of the batch's wall time: the batch's over the flights in it."""

    def __init__(self, controllers: Sequence[MPCController], by_member: bool | None = None):
        """`by_member`: as for LockstepDynamics. Raises ConfigError for no controllers or one that is
        not an MPCController."""
        if not controllers or not all(isinstance(c, MPCController) for c in controllers):
            raise ConfigError("lockstep flights need one MPCController per flight")
        self.controllers = list(controllers)
        self.dynamics = LockstepDynamics(by_member)
        self.alike = _alike([c.planner for c in self.controllers])  # and so is any subset of them

    def act(
        self, active: Sequence[int], observations: Sequence[Mapping[str, np.ndarray]]
    ) -> list[np.ndarray]:
        """The actions of the flights `active` (indices into `controllers`) on their observations."""
        start = time.perf_counter()
        chosen = [self.controllers[i] for i in active]
        prepared = [c.prepare(o) for c, o in zip(chosen, observations)]
        decisions = _Decisions(
            planners=[c.planner for c in chosen],
            dynamics=[c.dynamics for c in chosen],
            windows=[window for _, window, _ in prepared],
            objectives=[c.objective for c in chosen],
            x0=[torch.from_numpy(x).to(c.device) for c, (x, _, _) in zip(chosen, prepared)],
            guides=[guide for _, _, guide in prepared],
            batch=self.dynamics,
        )
        with torch.inference_mode():
            plans = plan_lockstep(decisions, self.alike)
        share = (time.perf_counter() - start) / len(chosen)
        return [
            c.finish(plan, x, window, time.perf_counter() - share)
            for c, plan, (x, window, _) in zip(chosen, plans, prepared)
        ]
