"""A stack of fully connected ReLU layers for E models at once, each layer one (E, in, out) tensor.

One weight tensor per layer lets an ensemble's members train and predict in one batched matrix
product (as mbrl-lib does) instead of a Python loop; the plain MLP is the E = 1 case.

With `skip` > 0 the first `skip` outputs also get a linear map of the inputs (a linear skip
connection): near hover a flyer's one-step change is mostly linear in the state and the actions, and
a network must otherwise build that map from ReLUs, to within what its data resolve (a robot with
lagging motors and latency is even closer to linear: the lag is a linear filter). `plain_layers`
gives the same function as a plain ReLU stack, the skip carried through every layer by 2 x skip
pass-through units (relu(z) - relu(-z) = z), so the fused rollout folds it unchanged.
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
        linear = torch.bmm(inputs.expand(self.skip.shape[0], -1, -1), self.skip)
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

    def plain_layers(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """(weights, biases) of a plain ReLU stack computing `forward` (see the module docstring)."""
        weights, biases = [w.detach() for w in self.weights], [b.detach() for b in self.biases]
        if self.skip is None:
            return weights, biases
        skip, k = self.skip.detach(), self.skip.shape[-1]
        members = skip.shape[0]

        def zeros(rows: int, columns: int) -> torch.Tensor:
            return torch.zeros(members, rows, columns, dtype=skip.dtype, device=skip.device)

        eye = torch.eye(2 * k, dtype=skip.dtype, device=skip.device).expand(members, -1, -1)
        out_w = [torch.cat([weights[0], skip, -skip], dim=2)]  # units relu(z), relu(-z), z = x W_skip
        out_b = [torch.cat([biases[0], zeros(1, 2 * k)], dim=2)]
        for w, b in zip(weights[1:-1], biases[1:-1]):  # hidden layers pass both through unchanged
            out_w.append(
                torch.cat(
                    [
                        torch.cat([w, zeros(w.shape[1], 2 * k)], dim=2),
                        torch.cat([zeros(2 * k, w.shape[2]), eye], dim=2),
                    ],
                    dim=1,
                )
            )
            out_b.append(torch.cat([b, zeros(1, 2 * k)], dim=2))
        recombine = zeros(2 * k, weights[-1].shape[2])
        recombine[:, :, :k] = torch.cat([eye[:, :k, :k], -eye[:, :k, :k]], dim=1)  # relu(z) - relu(-z)
        out_w.append(torch.cat([weights[-1], recombine], dim=1))
        out_b.append(biases[-1])
        return out_w, out_b
