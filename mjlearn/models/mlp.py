"""The paper's neural network model, eqs. (15)-(16): an MLP on [x (angles as cos/sin), u] -> change of x."""

from __future__ import annotations

import torch

from mjlearn.models.base import register_model
from mjlearn.models.neural import DirectNeuralModel


@register_model
class MLPModel(DirectNeuralModel):
    """ReLU MLP trained with MSE on normalised changes (Table I: 2 hidden layers of 100, lr 1e-3)."""

    name = "mlp"

    def _delta(self, x, u, member, context) -> torch.Tensor:
        return self._change(self._learned(x, u, context)[0])
