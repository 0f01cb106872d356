"""What the network models share: eq. (15) inputs, normalisation, the network, fitting and files.

A `NeuralModel` learns the normalised change of some target columns (all of them unless a subclass
says otherwise) with a `BatchedMLP`; subclasses choose the loss, the members and how the learned
change becomes the next state.
"""

from __future__ import annotations

import numpy as np
import torch

from mjlearn.models.base import DynamicsModel, Transitions
from mjlearn.models.features import Normalizer, encode_window, n_features
from mjlearn.models.networks import BatchedMLP
from mjlearn.models.training import NetworkConfig, train

# Variables the rigid-body dynamics of body-frame velocity, rates, roll and pitch do not depend on:
# where the robot is and which way it faces. Fed to a network trained near one point and heading,
# they are inputs it extrapolates in as soon as the robot drifts (the Ionocraft's yaw always drifts:
# it has no yaw authority). With invariant_inputs they are left out.
INVARIANT = ("x", "y", "z", "yaw")


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the learned (weight 1) columns."""
    return ((prediction - target) ** 2 * weights).sum(-1).mean() / weights.sum().clamp(min=1.0)


class NeuralModel(DynamicsModel):
    """Base of the network models; not registered itself."""

    Config = NetworkConfig
    heads = 1  # network outputs per learned column (2 for a mean and a log-variance)

    def _target_columns(self) -> np.ndarray:
        """Indices of the observation columns whose change the network learns."""
        return np.arange(len(self.variables))

    def _make_module(self, n_in: int, n_out: int, generator: torch.Generator) -> torch.nn.Module:
        return BatchedMLP(self.n_members, n_in, n_out, self.config.hidden, self.config.layers, generator)

    def _build(self) -> None:
        self._generator = torch.Generator().manual_seed(self.seed)
        self.columns = torch.as_tensor(self._target_columns(), device=self.device)
        keep = np.array([not (self.config.invariant_inputs and v in INVARIANT) for v in self.variables])
        self._keep_t = torch.as_tensor(keep, device=self.device)
        n_in = n_features(int(keep.sum()), int(self.angles[keep].sum()), self.history, self.n_inputs - 4)
        self.module = self._make_module(n_in, len(self.columns) * self.heads, self._generator).to(self.device)
        self.inputs: Normalizer | None = None
        self.targets: Normalizer | None = None

    # -- fitting -------------------------------------------------------------------------------------
    def _index_sets(self, n: int) -> torch.Tensor:
        """(E, n) training indices per member: every transition once."""
        return torch.arange(n, device=self.device).expand(self.n_members, n)

    def _loss(self, output: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        return masked_mse(output, target, weights)

    def _means(self, output: torch.Tensor) -> torch.Tensor:
        """(E, N, k) normalised mean change from the raw network output."""
        return output

    def _forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.module(features.expand(self.n_members, *features.shape))

    def _tensors(self, data: Transitions) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.as_tensor(data.x, device=self.device)
        u = torch.as_tensor(data.u, device=self.device)
        dx = torch.as_tensor(data.dx, device=self.device)
        context = torch.as_tensor(data.context, device=self.device)
        return self._encode(x, u, context), dx[:, self.columns]

    def _fit(self, train_data: Transitions, validation: Transitions | None, progress: bool) -> dict:
        self._build()  # a refit starts afresh from the seed, like a new model
        features, change = self._tensors(train_data)
        self.inputs, self.targets = Normalizer.for_inputs(features), Normalizer.for_targets(change)
        inputs = self.inputs.normalize(features).float()
        targets = self.targets.normalize(change).float()
        weights = self.targets.weights.float()

        def batch_loss(index: torch.Tensor) -> torch.Tensor:
            return self._loss(self.module(inputs[index]), targets[index], weights)

        validate = None
        if validation is not None:
            val_features, val_change = self._tensors(validation)
            val_inputs = self.inputs.normalize(val_features).float()
            val_targets = self.targets.normalize(val_change).float()

            def validate() -> float:
                mean = self._means(self._forward(val_inputs)).mean(0)
                return float(masked_mse(mean, val_targets, weights))

        history = train(
            self.module,
            batch_loss,
            self._index_sets(inputs.shape[0]),
            self.config,
            self._generator,
            validate,
            progress,
            description=self.name,
        )
        history["n_train"] = int(inputs.shape[0])
        history["constant_targets"] = [
            self.variables[int(c)] for c, w in zip(self.columns, weights) if w == 0
        ]
        return history

    # -- predicting ----------------------------------------------------------------------------------
    def _learned(self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """(E, N, k) raw network output for states x, actions u and their history windows."""
        return self._forward(self.inputs.normalize(self._encode(x, u, context)).float())

    def _encode(self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Eq. (15) features of the fed columns (all, or all but INVARIANT ones), history rows first."""
        return encode_window(x, u, context, self._angles_t, self._keep_t)

    def _change(self, means: torch.Tensor) -> torch.Tensor:
        """Normalised means (..., k) -> change of the target columns in state units (float32)."""
        return self.targets.denormalize(means)

    # -- files ---------------------------------------------------------------------------------------
    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        stats = {"inputs": self.inputs.to_json(), "targets": self.targets.to_json()}
        return stats, dict(self.module.state_dict())

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        self.inputs = Normalizer.from_json(stats["inputs"], self.device)
        self.targets = Normalizer.from_json(stats["targets"], self.device)
        self.module.load_state_dict(tensors, strict=True)
