"""MPPI: the plan is the cost-weighted average of candidates perturbed around the shifted last plan."""

from __future__ import annotations

import math

import torch

from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners.base import Plan, Planner
from mjlearn.suite.objectives import Objective


class MPPIPlanner(Planner):
    """Weights exp(-(J - J_min) / lambda), lambda = temperature x (mean J - J_min): a temperature that
    means the same whatever the robot's cost scale (the Ionocraft's costs are ~1e-5 of the Crazyflie's)."""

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
        for iteration in range(config.iterations):
            actions = self.sample(mean, self.sigma, n, horizon)
            actions[0] = mean
            if iteration == 0:
                self.with_guide(actions, guide)
            cost, _ = self.score(dynamics, objective, x0, actions)
            finite = torch.isfinite(cost)
            if not bool(finite.any()):
                return self.choose(
                    actions[:1], cost[:1], torch.full((1, horizon, len(dynamics.variables)), math.nan)
                )
            low = cost[finite].min()
            spread = float(cost[finite].mean() - low)
            weights = torch.softmax(
                -(cost - low) / (config.temperature * spread if spread > 0 else 1.0), dim=0
            )
            mean = torch.einsum("n,ntk->tk", weights.to(actions.dtype), actions).double()
        cost, states = self.score(dynamics, objective, x0, mean.unsqueeze(0))
        return self.choose(mean.unsqueeze(0), cost, states)
