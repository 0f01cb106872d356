"""Model inputs of eq. (15) and the normalisation shared by every learned model.

Angles enter as (cos, sin) so that -pi and pi are the same input. Inputs and targets are scaled to
zero mean and unit variance with statistics of the training split only. A target whose spread is
pure rounding (the Ionocraft's yaw-rate change has std ~1e-17 because it has no yaw torque) is held
constant at its mean instead: scaled to unit variance it would be amplified noise that dominates
the loss.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.robots.state import ANGLE_NAMES

CONSTANT_RATIO = 1e-9  # a target with std below this fraction of the largest target std is constant
INPUT_FLOOR = 1e-12  # an input with std below this (relative to 1 + |mean|) is not rescaled


def angle_mask(variables: Sequence[str]) -> np.ndarray:
    """Which observation columns are angles (named roll, pitch or yaw)."""
    return np.array([v in ANGLE_NAMES for v in variables], dtype=bool)


def encode(x: torch.Tensor, u: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Eq. (15): [non-angle x, cos(angles), sin(angles), u], in x's dtype."""
    theta = x[..., angles]
    return torch.cat([x[..., ~angles], torch.cos(theta), torch.sin(theta), u.to(x.dtype)], dim=-1)


def encode_window(
    x: torch.Tensor, u: torch.Tensor, context: torch.Tensor, angles: torch.Tensor, keep: torch.Tensor
) -> torch.Tensor:
    """Eq. (15) features of each history row (oldest first), then of (x, u): (N, (K + 1) * width).

    `context` (N, K, d + nu) holds rows [x_s, u_s] (mjlearn.data.history); `keep` masks the observation
    columns fed (all, or all but the invariant ones), in the window's rows as in x. The current u may
    carry channels after its nu actions (the window's rows hold actions only).
    """
    current = encode(x[..., keep], u, angles[keep])
    if context.shape[1] == 0:
        return current
    d = x.shape[-1]
    past = encode(context[..., :d][..., keep], context[..., d:], angles[keep])
    return torch.cat([past.flatten(-2), current], dim=-1)


def n_features(
    n_variables: int, n_angles: int, history: int = 0, n_channels: int = 0, n_actions: int = 4
) -> int:
    """Width of `encode_window`'s output: d variables of which n_angles are angles, plus the actions,
    for the current step and each of `history` past ones, plus the current step's channels."""
    return (n_variables + n_angles + n_actions) * (history + 1) + n_channels


def informative(std: np.ndarray) -> np.ndarray:
    """Which targets vary by more than rounding (see the module docstring)."""
    std = np.asarray(std, dtype=np.float64)
    return std > CONSTANT_RATIO * max(float(std.max(initial=0.0)), np.finfo(float).tiny)


@dataclass(frozen=True, eq=False)
class Normalizer:
    """Per-column affine scaling: z = (v - mean) / scale; constant target columns have scale 0."""

    mean: torch.Tensor  # (k,) float64 column means of the training split
    scale: torch.Tensor  # (k,) float64 column stds (0 for a constant target)

    @classmethod
    def for_inputs(cls, values: torch.Tensor) -> Normalizer:
        mean, std = values.double().mean(0), values.double().std(0, correction=0)
        return cls(mean, torch.where(std > INPUT_FLOOR * (1.0 + mean.abs()), std, torch.ones_like(std)))

    @classmethod
    def for_targets(cls, values: torch.Tensor) -> Normalizer:
        mean, std = values.double().mean(0), values.double().std(0, correction=0)
        keep = torch.as_tensor(informative(std.cpu().numpy()), device=std.device)
        return cls(mean, torch.where(keep, std, torch.zeros_like(std)))

    def __post_init__(self) -> None:
        safe = torch.where(self.scale > 0, self.scale, torch.ones_like(self.scale))
        object.__setattr__(self, "_inverse", self.weights / safe)  # 1/scale, 0 for constant columns

    @property
    def weights(self) -> torch.Tensor:
        """1 for learned columns, 0 for constant ones."""
        return (self.scale > 0).double()

    def normalize(self, values: torch.Tensor) -> torch.Tensor:
        return (values - self.mean.to(values.dtype)) * self._inverse.to(values.dtype)

    def denormalize(self, values: torch.Tensor) -> torch.Tensor:
        return values * self.scale.to(values.dtype) + self.mean.to(values.dtype)

    def to_json(self) -> dict:
        return {"mean": self.mean.tolist(), "scale": self.scale.tolist()}

    @classmethod
    def from_json(cls, stats: dict, device: torch.device) -> Normalizer:
        as_tensor = lambda key: torch.tensor(stats[key], dtype=torch.float64, device=device)  # noqa: E731
        return cls(as_tensor("mean"), as_tensor("scale"))
