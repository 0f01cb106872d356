"""A stack of fully connected ReLU layers for E models at once, each layer one (E, in, out) tensor.

One weight tensor per layer lets an ensemble's members train and predict in one batched matrix
product (as mbrl-lib does) instead of a Python loop; the plain MLP is the E = 1 case.

With `skip` > 0 the first `skip` outputs also get a linear map of the inputs (a linear skip
connection): near hover a flyer's one-step change is mostly linear in the state and the actions, and
a network must otherwise build that map from ReLUs, to within what its data resolve (a robot with
lagging motors and latency is even closer to linear: the lag is a linear filter). The fused rollout
folds the skip into its first layer's product (mjlearn.models.fused).
"""

from __future__ import annotations

import math

import torch
from torch import nn


class BatchedMLP(nn.Module):
    """(E, N, n_in) -> (E, N, n_out): `layers` hidden ReLU layers of `hidden` units per member, and a
    linear skip from the inputs to the first `skip` outputs (zero at first; see `set_skip`)."""

    def __init__(
        self,
        n_members: int,
        n_in: int,
        n_out: int,
        hidden: int,
        layers: int,
        generator: torch.Generator,
        skip: int = 0,
    ):
        super().__init__()
        sizes = [n_in, *([hidden] * layers), n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)  # torch.nn.Linear's default initialisation
            weight = (torch.rand(n_members, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            bias = (torch.rand(n_members, 1, fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))
        self.skip = nn.Parameter(torch.zeros(n_members, n_in, skip)) if skip else None

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        inputs, last = h, len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(bias, h, weight)
            if i < last:
                h = torch.relu(h)
        if self.skip is None:
            return h
        linear = torch.bmm(inputs, self.skip)
        return torch.cat([h[..., : linear.shape[-1]] + linear, h[..., linear.shape[-1] :]], dim=-1)

    @torch.no_grad()
    def set_skip(self, skip: torch.Tensor) -> None:
        """Start the skip at (n_in, skip) (a least-squares fit, say), for every member, and the layers'
        share of those outputs at zero: the network starts as that linear map and learns what it
        leaves (a random last layer would first add a random function as large as the data)."""
        self.skip.copy_(skip.to(self.skip).expand_as(self.skip))
        k = self.skip.shape[-1]
        self.weights[-1][..., :k] = 0.0
        self.biases[-1][..., :k] = 0.0
