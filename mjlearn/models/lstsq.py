"""The linear model of eqs. (13)-(14): delta-x = A x + B u + c, fitted in closed form (float64).

Columns are centred and scaled before the least-squares solve (thrusts of 1e-4 N beside positions of
0.5 m would otherwise make it ill-conditioned); `A` and `B` are mapped back to state coordinates, so
they compare directly with a linearisation of the physics (mjlearn.sim.linearize). With `history=K`, the
window's K rows [x_s, u_s] enter linearly too, through `H` (d, K (d + 4)), oldest row first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.models.base import DynamicsModel, ModelConfig, Transitions, register_model


@dataclass(frozen=True)
class LstsqConfig(ModelConfig):
    """The linear least-squares model."""

    bias: bool = True  # fit the constant term c (gravity minus hover thrust, for example)
    ridge: float = 0.0  # Tikhonov penalty on the scaled coefficients (0: plain least squares)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.ridge >= 0:
            raise ConfigError(f"ridge must be >= 0, got {self.ridge!r}")


@register_model
class LstsqModel(DynamicsModel):
    """Closed-form linear dynamics; `A` (d, d), `B` (d, 4 + channels), `c` (d,), `H` (d, K (d + 4))
    in state coordinates."""

    name = "lstsq"
    Config = LstsqConfig
    seeded = False

    def _build(self) -> None:
        d = len(self.variables)
        self.A = torch.zeros(d, d, dtype=torch.float64, device=self.device)
        self.B = torch.zeros(d, self.n_inputs, dtype=torch.float64, device=self.device)
        self.c = torch.zeros(d, dtype=torch.float64, device=self.device)
        self.H = torch.zeros(d, self.history * (d + self.n_actions), dtype=torch.float64, device=self.device)

    def _fit(self, train: Transitions, validation: Transitions | None, progress: bool) -> dict:
        inputs = self._inputs(train)
        mean = inputs.mean(0) if self.config.bias else np.zeros(inputs.shape[1])
        std = inputs.std(0)
        std = np.where(std > 1e-12 * (1.0 + np.abs(mean)), std, 1.0)
        scaled = (inputs - mean) / std
        target = train.dx - train.dx.mean(0) if self.config.bias else train.dx
        if self.config.ridge > 0:
            gram = scaled.T @ scaled + self.config.ridge * np.eye(scaled.shape[1])
            weights = np.linalg.solve(gram, scaled.T @ target)
        else:
            weights = np.linalg.lstsq(scaled, target, rcond=None)[0]
        coefficients = weights / std[:, None]  # (d + 4 + k + K (d + 4), d): unscaled
        offset = (train.dx.mean(0) - mean @ coefficients) if self.config.bias else np.zeros(train.dx.shape[1])
        d = len(self.variables)
        as_tensor = lambda a: torch.as_tensor(np.ascontiguousarray(a), device=self.device)  # noqa: E731
        self.A, self.B, self.H, self.c = (
            as_tensor(coefficients[:d].T),
            as_tensor(coefficients[d : d + self.n_inputs].T),
            as_tensor(coefficients[d + self.n_inputs :].T),
            as_tensor(offset),
        )
        history = {
            "n_train": int(train.x.shape[0]),
            "train_mse": float(np.mean((self._numpy(train) - train.dx) ** 2)),
        }
        if validation is not None:
            history["val_mse"] = float(np.mean((self._numpy(validation) - validation.dx) ** 2))
        return history

    @staticmethod
    def _inputs(data: Transitions) -> np.ndarray:
        """[x, u (with any channels), the window's rows flattened oldest first]: the regressors."""
        n, k, width = data.context.shape
        return np.concatenate([data.x, data.u, data.context.reshape(n, k * width)], axis=1)

    def _numpy(self, data: Transitions) -> np.ndarray:
        weights = torch.cat([self.A, self.B, self.H], dim=1).cpu().numpy()
        return self._inputs(data) @ weights.T + self.c.cpu().numpy()

    def _delta(self, x, u, member, context) -> torch.Tensor:
        x, u = x.double(), u.double()
        delta = x @ self.A.T + u @ self.B.T + self.c
        return delta + context.double().flatten(1) @ self.H.T if self.history else delta

    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        tensors = {"A": self.A, "B": self.B, "c": self.c}
        return {}, {**tensors, "H": self.H} if self.history else tensors  # history-0 files stay as they were

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        for key in ("A", "B", "c", "H") if self.history else ("A", "B", "c"):
            if tensors[key].shape != getattr(self, key).shape:
                raise ValueError(
                    f"{key} has shape {tuple(tensors[key].shape)}, expected {tuple(getattr(self, key).shape)}"
                )
            setattr(self, key, tensors[key].double())
