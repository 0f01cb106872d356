"""Supervised fitting of a policy to labelled states: minibatch Adam on the thrust error.

The loss is the mean squared difference between the policy's thrusts (before clipping, so a label at
the actuator limit still pulls) and the labels, in units of the policy's action scale. An MPC's labels
are noisy (a sampling planner's choice carries its samples' noise), so a share of the labels can be
held out: the weights of the epoch with the lowest held-out loss are kept, which stops the network
from fitting the noise.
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
    epochs: int,
    batch_size: int,
    lr: float,
    generator: torch.Generator,
    validation: float = 0.0,
) -> dict:
    """Fit `policy` to thrust labels `actions` (n, 4) at `states` (n, d), holding out the `validation`
    share of them to choose the epoch kept; return the losses ("loss", and "val_loss", "best_epoch").

    Raises ConfigError when the shapes disagree or training diverges.
    """
    x = torch.as_tensor(np.asarray(states, dtype=np.float64))
    u = torch.as_tensor(np.asarray(actions, dtype=np.float64))
    if x.ndim != 2 or x.shape[1] != len(policy.variables) or u.shape != (x.shape[0], 4):
        raise ConfigError(
            f"policy labels: expected states (n, {len(policy.variables)}) and actions (n, 4), got "
            f"{tuple(x.shape)} and {tuple(u.shape)}"
        )
    order = torch.randperm(x.shape[0], generator=generator)
    held = int(round(validation * x.shape[0])) if x.shape[0] > 1 else 0
    val, train = order[:held], order[held:]

    def loss_on(index: torch.Tensor) -> torch.Tensor:
        error = (policy.raw_actions(x[index]) - u[index]) / policy.action_scale
        return error.square().mean()

    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    steps = math.ceil(len(train) / batch_size)
    history: dict = {"loss": math.nan}
    best, best_state = math.inf, None
    for epoch in range(epochs):
        shuffled = train[torch.randperm(len(train), generator=generator)]
        total = 0.0
        for step in range(steps):
            loss = loss_on(shuffled[step * batch_size : (step + 1) * batch_size])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss.detach())
        history["loss"] = total / steps
        if not math.isfinite(history["loss"]):
            raise ConfigError(f"policy imitation diverged (loss {history['loss']}); lower its lr")
        if held:
            with torch.no_grad():
                value = float(loss_on(val))
            if value < best:
                best, best_state = value, copy.deepcopy(policy.network.state_dict())
                history.update(val_loss=value, best_epoch=epoch + 1)
    if best_state is not None:
        policy.network.load_state_dict(best_state)
    return history
