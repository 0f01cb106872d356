"""Supervised fitting of a policy to labelled states: minibatch Adam on the thrust error.

The loss is the mean squared difference between the policy's thrusts (before clipping, so a label at
the actuator limit still pulls) and the labels, in units of the policy's action scale. An MPC's labels
are noisy (a sampling planner's choice carries its samples' noise), so labels can be held out (whole
rollouts: neighbouring states of one rollout are near copies): the weights of the epoch with the
lowest held-out loss are kept, which stops the network from fitting the noise.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from mjlearn.controllers.policy import Policy
from mjlearn.errors import ConfigError


def fit_policy(
    policy: Policy,
    states: np.ndarray,
    actions: np.ndarray,
    *,
    steps: int,
    batch_size: int,
    lr: float,
    generator: torch.Generator,
    held_out: tuple[np.ndarray, ...] | None = None,
    checks: int = 50,
    references: np.ndarray | None = None,
) -> dict:
    """Fit `policy` to thrust labels `actions` (n, nu) at `states` (n, d) (with their (n, H + 1, 3)
    `references`, for a policy that tracks one) in `steps` Adam steps (passes over shuffled labels; a
    number of steps, not of epochs, trains as well on 300 labels as on 8000). With `held_out` (states,
    actions[, references]), the loss on them is checked `checks` times and the best weights kept.
    Return the losses ("loss": the last pass's mean training loss; "val_loss", "best_step").

    Raises ConfigError when the shapes disagree or training diverges.
    """
    x, u, r = _tensors(policy, states, actions, references)
    val = _tensors(policy, *held_out) if held_out is not None and len(held_out[0]) else None

    def loss_on(xs: torch.Tensor, us: torch.Tensor, rs: torch.Tensor | None) -> torch.Tensor:
        error = (policy.raw_actions(xs, rs) - us) / policy.action_scale
        return error.square().mean()

    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    per_pass = math.ceil(x.shape[0] / batch_size)
    every = max(1, steps // checks)
    history: dict = {"loss": math.nan}
    best, best_state, total, count = math.inf, None, 0.0, 0
    for step in range(steps):
        position = step % per_pass
        if position == 0:  # a fresh pass over the labels
            order, total, count = torch.randperm(x.shape[0], generator=generator), 0.0, 0
        index = order[position * batch_size : (position + 1) * batch_size]
        loss = loss_on(x[index], u[index], None if r is None else r[index])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total, count = total + float(loss.detach()), count + 1
        if not math.isfinite(total):
            raise ConfigError(f"policy imitation diverged (loss {float(loss)}); lower its lr")
        if val is not None and ((step + 1) % every == 0 or step == steps - 1):
            with torch.no_grad():
                value = float(loss_on(*val))
            if value < best:
                best, best_state = value, copy.deepcopy(policy.network.state_dict())
                history.update(val_loss=value, best_step=step + 1)
    history["loss"] = total / max(count, 1)  # mean over the last pass
    if best_state is not None:
        policy.network.load_state_dict(best_state)
    return history


def _tensors(
    policy: Policy, states: np.ndarray, actions: np.ndarray, references: np.ndarray | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    x = torch.as_tensor(np.asarray(states, dtype=np.float64))
    u = torch.as_tensor(np.asarray(actions, dtype=np.float64))
    r = None if references is None else torch.as_tensor(np.asarray(references, dtype=np.float64))
    nu = policy.robot.nu
    if x.ndim != 2 or x.shape[1] != len(policy.variables) or u.shape != (x.shape[0], nu) or not len(x):
        raise ConfigError(
            f"policy labels: expected states (n >= 1, {len(policy.variables)}) and actions (n, {nu}), got "
            f"{tuple(x.shape)} and {tuple(u.shape)}"
        )
    return x, u, r
