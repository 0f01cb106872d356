"""Random shooting: Algorithm 1 (one action held over the horizon) and per-step random sequences."""

from __future__ import annotations

import torch

from mjlearn.errors import ConfigError
from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners.base import Plan, Planner
from mjlearn.suite.objectives import Objective


class ShootingPlanner(Planner):
    """Algorithm 1: N random actions around hover (sigma_u), each tiled over T; the best one's action.
    Its candidates hold one action over the horizon, so it takes no guide (a sequence)."""

    guides = False

    def plan(
        self,
        dynamics: TrajectoryDynamics,
        objective: Objective,
        x0: torch.Tensor,
        guide: torch.Tensor | None = None,
    ) -> Plan:
        if guide is not None:
            raise ConfigError("the shooting planner holds one action over the horizon and takes no guide")
        n, horizon = self.config.samples, self.config.horizon
        held = self.sample(self.hover, self.sigma, n)  # lines 1-3
        actions = held.unsqueeze(1).expand(n, horizon, self.nu)  # line 4: tile to depth T
        cost, states = self.score(dynamics, objective, x0, actions)  # lines 5-8
        return self.choose(actions, cost, states)  # lines 9-10


class RandomPlanner(Planner):
    """N independent random sequences around hover, a fresh action per step; with a warm start the
    last plan (shifted) is one more candidate, so a good plan is kept until a better one turns up."""

    def plan(
        self,
        dynamics: TrajectoryDynamics,
        objective: Objective,
        x0: torch.Tensor,
        guide: torch.Tensor | None = None,
    ) -> Plan:
        n, horizon = self.config.samples, self.config.horizon
        actions = self.with_guide(self.sample(self.hover, self.sigma, n, horizon), guide)
        if self.last is not None and self.config.warm_start:
            actions[0] = self.nominal()
        cost, states = self.score(dynamics, objective, x0, actions)
        return self.choose(actions, cost, states)
