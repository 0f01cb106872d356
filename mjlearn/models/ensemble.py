"""Probabilistic ensemble (PETS, Chua et al. 2018): E Gaussian MLPs on bootstraps, one weight tensor.

Each member outputs a mean and a log-variance of the normalised change, trained by Gaussian negative
log-likelihood. The log-variance is soft-clamped between a learned maximum and minimum (with a small
penalty that keeps the bounds tight), so it can neither explode nor collapse off the data.
Prediction is the members' mean; `member` picks one member's mean per row, for trajectory sampling
(TS1: a random member per step; TS-inf: one member per trajectory). The predicted variance is the
members' mean aleatoric variance plus the variance of their means (epistemic).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import nn
from torch.nn import functional as F

from mjlearn.errors import ConfigError
from mjlearn.models.base import register_model
from mjlearn.models.networks import BatchedMLP
from mjlearn.models.neural import DirectNeuralModel
from mjlearn.models.training import NetworkConfig


@dataclass(frozen=True)
class EnsembleConfig(NetworkConfig):
    """A PETS ensemble and its training."""

    members: int = 5  # ensemble size E
    bootstrap: bool = True  # each member trains on its own resample (with replacement) of the data
    bound_penalty: float = 0.01  # weight of (max_logvar - min_logvar) in the loss

    outputs_per_variable: ClassVar[int] = 2  # each member's mean and log-variance

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.members, int) or self.members < 1:
            raise ConfigError(f"members must be a whole number >= 1, got {self.members!r}")

    @property
    def n_members(self) -> int:
        return self.members


class GaussianEnsemble(nn.Module):
    """The batched network plus the learned log-variance bounds."""

    def __init__(self, net: BatchedMLP, n_out: int):
        super().__init__()
        self.net = net
        self.max_logvar = nn.Parameter(torch.full((n_out,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((n_out,), -10.0))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        mean, logvar = self.net(h).chunk(2, dim=-1)
        logvar = self.max_logvar - F.softplus(self.max_logvar - logvar)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return torch.cat([mean, logvar], dim=-1)


@register_model
class EnsembleModel(DirectNeuralModel):
    """E = 5 probabilistic members; `predict` is their mean unless `member` picks one per row."""

    name = "ensemble"
    has_variance = True
    Config = EnsembleConfig
    heads = 2

    @property
    def n_members(self) -> int:  # type: ignore[override]
        return self.config.members

    def _make_module(self, n_in: int, n_out: int, generator: torch.Generator) -> nn.Module:
        return GaussianEnsemble(super()._make_module(n_in, n_out, generator), n_out // 2)

    def _network(self) -> BatchedMLP:
        return self.module.net

    def _index_sets(self, n: int) -> torch.Tensor:
        if not self.config.bootstrap:
            return super()._index_sets(n)
        return torch.randint(0, n, (self.n_members, n), generator=self._generator).to(self.device)

    def _loss(self, output: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        mean, logvar = output.chunk(2, dim=-1)
        nll = ((mean - target) ** 2 * torch.exp(-logvar) + logvar) * weights
        penalty = (self.module.max_logvar - self.module.min_logvar) * weights
        return nll.sum(-1).mean() / weights.sum() + self.config.bound_penalty * penalty.sum() / weights.sum()

    def _means(self, output: torch.Tensor) -> torch.Tensor:
        return output.chunk(2, dim=-1)[0]

    def _delta(self, x, u, member, context) -> torch.Tensor:
        means = self._means(self._learned(x, u, context))  # (E, N, d)
        if member is None:
            return self._change(means.mean(0))
        return self._change(means[member, torch.arange(x.shape[0], device=self.device)])

    def _delta_variance(self, x, u, context) -> tuple[torch.Tensor, torch.Tensor]:
        means, logvar = self._learned(x, u, context).chunk(2, dim=-1)
        variance = torch.exp(logvar).mean(0) + means.var(0, correction=0)
        scale = self.targets.scale.to(variance.dtype)
        return self._change(means.mean(0)), variance * scale**2
