"""The cross-entropy method: refit a Gaussian over action sequences to the elite candidates."""

from __future__ import annotations

import torch

from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners.base import Plan, Planner
from mjlearn.suite.objectives import Objective


class CEMPlanner(Planner):
    """Sample around the mean (the shifted last plan), keep the elites, refit, repeat; the mean itself
    is always a candidate, and the best sequence seen in any round is the plan."""

    def plan(
        self,
        dynamics: TrajectoryDynamics,
        objective: Objective,
        x0: torch.Tensor,
        guide: torch.Tensor | None = None,
    ) -> Plan:
        config = self.config
        n, horizon = config.samples, config.horizon
        mean = self.nominal()
        std = self.sigma.expand_as(mean).clone()
        best_actions, best_cost, best_states = None, None, None
        for iteration in range(config.iterations):
            actions = self.sample(mean, std, n, horizon)
            actions[0] = mean
            if iteration == 0:
                self.with_guide(actions, guide)
            cost, states = self.score(dynamics, objective, x0, actions)
            order = torch.argsort(cost)
            if best_cost is None or cost[order[0]] < best_cost[0]:
                best_actions, best_cost, best_states = actions[order[:1]], cost[order[:1]], states[order[:1]]
            elites = actions[order[: config.elites]]
            mean = config.smoothing * mean + (1 - config.smoothing) * elites.mean(dim=0)
            refit = elites.std(dim=0) if config.elites > 1 else torch.zeros_like(std)
            std = (config.smoothing * std + (1 - config.smoothing) * refit).clamp_min(
                config.min_sigma_fraction * self.sigma
            )
        return self.choose(best_actions, best_cost, best_states)
