"""A policy trained by gradient through the learned model (backpropagation through time).

Each iteration draws a batch of starts (like the task's and the data's), flies the policy through the
differentiable model over the horizon, and takes an Adam step on the mean of the task's cost over the
predicted trajectory: the MPC's own objective (`mjlearn.suite.objectives`), the same terms and weights, so
the policy is asked exactly what the MPC is asked. For an ensemble each trajectory follows one
randomly drawn member throughout (trajectory sampling, as PETS and PILCO-style particle methods do),
so the policy must work on every member, not only on their mean. The loss is divided by the hover
policy's cost on the first batch (a fixed constant), which keeps Adam's steps and the gradient clip
meaningful for a robot whose costs are 1e-6 in SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.controllers.policy import Policy, PolicyConfig
from mjlearn.core.budgets import FLOAT64, Need, check_sizes, training_need
from mjlearn.data.history import pad, shift
from mjlearn.errors import ConfigError, check_positive
from mjlearn.policies.starts import StartSampler
from mjlearn.suite.objectives import Objective


@dataclass(frozen=True)
class BPTTConfig:
    """Gradient steps through the model."""

    iterations: int = 300  # Adam steps, each on a fresh batch of starts
    batch_size: int = 128  # trajectories per step
    horizon: int | None = None  # control steps flown per trajectory (default: twice the MPC's horizon)
    lr: float = 1e-3  # Adam learning rate
    clip: float = 1.0  # gradient norm clip (of the normalised loss)

    def __post_init__(self) -> None:
        for name in ("iterations", "batch_size", "horizon"):
            value = getattr(self, name)
            if value is None and name == "horizon":
                continue
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"bptt {name} must be a whole number >= 1, got {value!r}")
        check_positive("bptt lr", self.lr)
        check_positive("bptt clip", self.clip)
        check_sizes(self, "bptt")

    def memory_needs(
        self, network: PolicyConfig, n_variables: int, model_units: int, mpc_horizon: int
    ) -> list[Need]:
        """What training a policy of `network` through a model of `model_units` units per row holds at
        once: every step's activations of the policy and the model, kept for the gradient (the horizon
        defaults to twice the MPC's), and the policy's weights and Adam state, in float64 values."""
        horizon = self.horizon or 2 * mpc_horizon
        per_step = (
            network.hidden * network.layers + 4 + n_variables + model_units // 2
        )  # the model's: float32
        return [
            training_need(
                f"{network.field}, bptt batch_size x horizon",
                f"{self.batch_size} x {horizon}",
                network.parameters(n_variables),
                self.batch_size * horizon * per_step,
                FLOAT64,
                "the policy's weights and Adam state and every step's activations, kept for the gradient",
            )
        ]


def predicted_cost(
    policy: Policy, model, objective: Objective, x0: torch.Tensor, horizon: int, member: torch.Tensor | None
) -> torch.Tensor:
    """(N,) the objective over the trajectory the model predicts under the policy from x0 (N, d).

    A model with history sees each step's window shifted along the trajectory, starting from a
    start with no past (mjlearn.data.history's padding), as a flight's first step has none.
    """
    x, states, actions, context = x0, [], [], None
    for _ in range(horizon):
        u = policy.actions(x)
        if model.history and context is None:
            context = pad(x, u, model.history)
        x_next = model.predict_differentiable(x, u, member, context)
        if model.history:
            context = shift(context, x, u)
        x = x_next
        states.append(x)
        actions.append(u)
    return objective(torch.stack(states, dim=1), torch.stack(actions, dim=1))


def train_bptt(
    policy: Policy,
    model,
    objective: Objective,
    starts: StartSampler,
    config: BPTTConfig,
    horizon: int,
    generator: torch.Generator,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Train `policy` through `model` (a fitted mjlearn model) for `horizon` steps; return the history.

    Raises ConfigError when the model is not differentiable or the training diverges.
    """
    if not hasattr(model, "predict_differentiable"):
        raise ConfigError(f"bptt needs a differentiable learned model, got {type(model).__name__}")
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr)
    members = int(getattr(model, "n_members", 1))
    scale, history = None, []
    for iteration in range(config.iterations):
        x0 = torch.from_numpy(starts.sample(config.batch_size)).to(model.device)
        member = (
            torch.randint(members, (config.batch_size,), generator=generator).to(model.device)
            if members > 1
            else None
        )
        cost = predicted_cost(policy, model, objective, x0, horizon, member)
        finite = torch.isfinite(cost)
        if not bool(finite.any()):
            raise ConfigError("bptt: every predicted trajectory diverged; lower the lr or the horizon")
        mean = cost[finite].mean()
        if scale is None:
            scale = float(mean.detach())
            scale = scale if math.isfinite(scale) and scale > 0 else 1.0
        loss = mean / scale
        optimizer.zero_grad(set_to_none=True)
        loss.backward(inputs=policy.parameters())
        torch.nn.utils.clip_grad_norm_(policy.parameters(), config.clip)
        optimizer.step()
        history.append(float(loss.detach()))
        if log and (iteration % 50 == 0 or iteration == config.iterations - 1):
            log(f"bptt step {iteration}: cost {history[-1]:.4g} x the hover policy's")
    return {
        "horizon": horizon,
        "iterations": config.iterations,
        "cost_first": history[0],
        "cost_last": float(np.mean(history[-10:])),
        "diverged_last": int((~finite).sum()),
    }
