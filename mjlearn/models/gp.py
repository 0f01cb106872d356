"""Exact Gaussian-process regression, one GP per output, with predictive variance.

Inputs are eq. (15)'s features (of the history window's rows too, with `history`), normalised like
the networks'; each output has an RBF kernel with
one length scale per input (ARD), a signal and a noise variance, fitted by maximising the marginal
likelihood with Adam in torch (float64). Exact GPs cost O(n^3) time and O(n^2) memory per output in
the number n of training points (and O(n) per predicted mean, O(n^2) per predicted variance), so the
model keeps a random subsample of at most `max_points` transitions and fits hyperparameters on a
smaller one: this is a model for small data sets, not a way around the scaling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tqdm import tqdm

from mjlearn.core.budgets import FLOAT64, Need
from mjlearn.errors import ConfigError
from mjlearn.models.base import DynamicsModel, ModelConfig, Transitions, register_model
from mjlearn.models.features import Normalizer, encode_window


@dataclass(frozen=True)
class GPConfig(ModelConfig):
    """The exact GP and its hyperparameter fit."""

    max_points: int = 2000  # training transitions kept (random subsample): O(n^3) to factorise
    hyper_points: int = 300  # transitions (a subset of those kept) for the marginal-likelihood fit
    iterations: int = 60  # Adam steps on the negative log marginal likelihood
    lr: float = 0.08  # Adam learning rate on the log hyperparameters
    jitter: float = 1e-6  # added to the kernel diagonal for a stable Cholesky factor
    chunk: int = 512  # predicted rows per block, bounding memory at outputs x chunk x n

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("max_points", "hyper_points", "iterations", "chunk"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")

    def memory_needs(self, n_variables: int, n_channels: int = 0, rows: int | None = None) -> list[Need]:
        """The kernel matrices and their factors, one per output, of the points kept (max_points, or
        the `rows` transitions where fewer), float64."""
        n = self.max_points if rows is None else min(self.max_points, rows)
        hyper, chunk = min(self.hyper_points, n), min(self.chunk, n)
        kernels = n_variables * FLOAT64 * (3 * n * n + 4 * hyper * hyper + 2 * chunk * n)
        return [Need("gp max_points", str(n), kernels, "the GP's kernel matrices and their factors")]


def rbf(a: torch.Tensor, b: torch.Tensor, log_ell: torch.Tensor, log_sf2: torch.Tensor) -> torch.Tensor:
    """(n, p), (m, p) inputs -> (outputs, n, m) ARD RBF kernels, one per row of log_ell (outputs, p)."""
    scale = torch.exp(-log_ell)[:, None, :]
    a, b = a[None] * scale, b[None] * scale
    distance = (a**2).sum(-1)[:, :, None] + (b**2).sum(-1)[:, None, :] - 2.0 * a @ b.transpose(1, 2)
    return torch.exp(log_sf2)[:, None, None] * torch.exp(-0.5 * distance.clamp(min=0.0))


@register_model
class GPModel(DynamicsModel):
    """Independent exact GPs per output on a subsample; `predict_with_variance` gives their variance."""

    name = "gp"
    has_variance = True
    Config = GPConfig

    def _build(self) -> None:
        self.inputs: Normalizer | None = None
        self.targets: Normalizer | None = None

    def _fit(self, train: Transitions, validation: Transitions | None, progress: bool) -> dict:
        generator = torch.Generator().manual_seed(self.seed)
        x = torch.as_tensor(train.x, device=self.device)
        u, context = (torch.as_tensor(a, device=self.device) for a in (train.u, train.context))
        features = self._features(x, u, context)
        change = torch.as_tensor(train.dx, device=self.device)
        self.inputs, self.targets = Normalizer.for_inputs(features), Normalizer.for_targets(change)
        keep = torch.randperm(x.shape[0], generator=generator)[: self.config.max_points].to(self.device)
        self.X = self.inputs.normalize(features[keep])
        self.Y = self.targets.normalize(change[keep])
        n_out, n_in = self.Y.shape[1], self.X.shape[1]
        log_ell = torch.full((n_out, n_in), 0.5 * math.log(n_in), dtype=torch.float64, device=self.device)
        log_sf2 = torch.zeros(n_out, dtype=torch.float64, device=self.device)
        log_sn2 = torch.full((n_out,), math.log(1e-2), dtype=torch.float64, device=self.device)
        params = [p.requires_grad_() for p in (log_ell, log_sf2, log_sn2)]
        optimizer = torch.optim.Adam(params, lr=self.config.lr)
        hx, hy = self.X[: self.config.hyper_points], self.Y[: self.config.hyper_points]
        weights = self.targets.weights
        history: dict = {"nlml": []}
        for _ in tqdm(range(self.config.iterations), desc=self.name, disable=not progress, leave=False):
            loss = (self._nlml(hx, hy, log_ell, log_sf2, log_sn2) * weights).sum() / hx.shape[0]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            history["nlml"].append(float(loss.detach()))
        self.log_ell, self.log_sf2, self.log_sn2 = (p.detach() for p in params)
        self._factorise()
        history.update(
            n_train=int(x.shape[0]),
            n_points=int(self.X.shape[0]),
            noise_std=torch.exp(0.5 * self.log_sn2).tolist(),
        )
        return history

    def _nlml(self, x, y, log_ell, log_sf2, log_sn2) -> torch.Tensor:
        """(outputs,) negative log marginal likelihood of each output's GP."""
        chol = self._cholesky(x, log_ell, log_sf2, log_sn2)
        alpha = torch.cholesky_solve(y.T[:, :, None], chol)
        fit = 0.5 * (y.T[:, :, None] * alpha).sum((1, 2))
        return (
            fit
            + torch.log(torch.diagonal(chol, dim1=1, dim2=2)).sum(1)
            + 0.5 * x.shape[0] * math.log(2 * math.pi)
        )

    def _cholesky(self, x, log_ell, log_sf2, log_sn2) -> torch.Tensor:
        kernel = rbf(x, x, log_ell, log_sf2)
        eye = torch.eye(x.shape[0], dtype=x.dtype, device=x.device)
        return torch.linalg.cholesky(kernel + (torch.exp(log_sn2)[:, None, None] + self.config.jitter) * eye)

    def _factorise(self) -> None:
        self.chol = self._cholesky(self.X, self.log_ell, self.log_sf2, self.log_sn2)
        self.alpha = torch.cholesky_solve(self.Y.T[:, :, None], self.chol)  # (outputs, n, 1)

    def _features(self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        every = torch.ones_like(self._angles_t)
        return encode_window(x.double(), u.double(), context.double(), self._angles_t, every)

    def _blocks(self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor, variance: bool):
        features = self.inputs.normalize(self._features(x, u, context))
        for start in range(0, features.shape[0], self.config.chunk):
            cross = rbf(features[start : start + self.config.chunk], self.X, self.log_ell, self.log_sf2)
            mean = (cross @ self.alpha)[..., 0].T  # (rows, outputs)
            if not variance:
                yield mean, None
                continue
            solved = torch.linalg.solve_triangular(self.chol, cross.transpose(1, 2), upper=False)
            var = torch.exp(self.log_sf2) - (solved**2).sum(1).T + torch.exp(self.log_sn2)
            yield mean, var.clamp(min=0.0)

    def _delta(self, x, u, member, context) -> torch.Tensor:
        means = torch.cat([m for m, _ in self._blocks(x, u, context, variance=False)])
        return self.targets.denormalize(means)

    def _delta_variance(self, x, u, context) -> tuple[torch.Tensor, torch.Tensor]:
        means, variances = zip(*self._blocks(x, u, context, variance=True))
        scale = self.targets.scale
        return self.targets.denormalize(torch.cat(means)), torch.cat(variances) * scale**2

    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        stats = {"inputs": self.inputs.to_json(), "targets": self.targets.to_json()}
        tensors = {
            "X": self.X,
            "Y": self.Y,
            "log_ell": self.log_ell,
            "log_sf2": self.log_sf2,
            "log_sn2": self.log_sn2,
        }
        return stats, tensors

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        self.inputs = Normalizer.from_json(stats["inputs"], self.device)
        self.targets = Normalizer.from_json(stats["targets"], self.device)
        self.X, self.Y = tensors["X"].double(), tensors["Y"].double()
        self.log_ell, self.log_sf2, self.log_sn2 = (
            tensors[k].double() for k in ("log_ell", "log_sf2", "log_sn2")
        )
        n_in = self.X.shape[1]
        if self.log_ell.shape != (self.Y.shape[1], n_in) or self.Y.shape[1] != len(self.variables):
            raise ValueError("GP hyperparameters do not match the stored training points")
        self._factorise()
