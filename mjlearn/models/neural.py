"""What the network models share: eq. (15) inputs, normalisation, the network, fitting and files.

A `NeuralModel` learns the normalised change of some target columns (all of them unless a subclass
says otherwise) with a `BatchedMLP`; subclasses choose the loss, the members and how the learned
change becomes the next state.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.models.base import DynamicsModel, Transitions
from mjlearn.models.features import Normalizer, encode_window, n_features
from mjlearn.models.fused import FoldedNetwork, FusedRollout, fold
from mjlearn.models.networks import BatchedMLP
from mjlearn.models.train_log import TRAIN_LOG, write_train_log
from mjlearn.models.training import NetworkConfig, train

# Variables the rigid-body dynamics of body-frame velocity, rates, roll and pitch do not depend on:
# where the robot is and which way it faces. Fed to a network trained near one point and heading,
# they are inputs it extrapolates in as soon as the robot drifts (the Ionocraft's yaw always drifts:
# it has no yaw authority). With invariant_inputs they are left out.
INVARIANT = ("x", "y", "z", "yaw")


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the learned (weight 1) columns."""
    return ((prediction - target) ** 2 * weights).sum(-1).mean() / weights.sum().clamp(min=1.0)


def least_squares(inputs: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """(n_in, k) ridge least-squares map of normalised inputs to normalised targets (float64 solve;
    the tiny ridge keeps constant or collinear features from making it singular)."""
    x, y = inputs.double(), targets.double()
    gram = x.T @ x + 1e-6 * x.shape[0] * torch.eye(x.shape[1], dtype=x.dtype, device=x.device)
    return torch.linalg.solve(gram, x.T @ y).float()


@dataclass(frozen=True)
class FitTensors:
    """A fit's normalised inputs (n, f) and targets (n, k), the learned columns' weights (k,), and the
    validation's inputs and targets (None without validation data)."""

    inputs: torch.Tensor
    targets: torch.Tensor
    weights: torch.Tensor
    val_inputs: torch.Tensor | None
    val_targets: torch.Tensor | None

    def __post_init__(self) -> None:
        if self.inputs.shape[0] != self.targets.shape[0] or (self.val_inputs is None) != (
            self.val_targets is None
        ):
            raise ConfigError(
                "fit tensors: inputs and targets must have the same rows, validation both or neither"
            )


class NeuralModel(DynamicsModel):
    """Base of the network models; not registered itself."""

    Config = NetworkConfig
    heads = 1  # network outputs per learned column (2 for a mean and a log-variance)

    def _target_columns(self) -> np.ndarray:
        """Indices of the observation columns whose change the network learns."""
        return np.arange(len(self.variables))

    def _make_module(self, n_in: int, n_out: int, generator: torch.Generator) -> torch.nn.Module:
        """The batched layers, with a linear skip to the learned means with `linear_skip`."""
        skip = len(self._target_columns()) if self.config.linear_skip else 0
        c = self.config
        return BatchedMLP(self.n_members, n_in, n_out, c.hidden, c.layers, generator, skip=skip)

    def _network(self) -> BatchedMLP:
        """The batched layers, whose first outputs are the normalised change of the learned columns."""
        return self.module

    def _build(self) -> None:
        self._generator = torch.Generator().manual_seed(self.seed)
        self.columns = torch.as_tensor(self._target_columns(), device=self.device)
        keep = np.array([not (self.config.invariant_inputs and v in INVARIANT) for v in self.variables])
        self._keep_t = torch.as_tensor(keep, device=self.device)
        n_in = n_features(
            int(keep.sum()), int(self.angles[keep].sum()), self.history, len(self.channels), self.n_actions
        )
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
        tensors = self.fit_tensors(train_data, validation)
        inputs, targets, weights = tensors.inputs, tensors.targets, tensors.weights

        def batch_loss(index: torch.Tensor) -> torch.Tensor:
            return self._loss(self.module(inputs[index]), targets[index], weights)

        validate = None
        if tensors.val_inputs is not None:

            def validate() -> float:
                mean = self._means(self._forward(tensors.val_inputs)).mean(0)
                return float(masked_mse(mean, tensors.val_targets, weights))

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
        return self.fit_history(history, tensors)

    def fit_tensors(self, train_data: Transitions, validation: Transitions | None) -> FitTensors:
        """Start afresh from the seed, like a new model (a refit too), set the normalisations (and the
        linear skip) from the training data, and return the fit's normalised tensors (a stacked fit
        of several models, mjlearn.models.stacked, takes each model's from here)."""
        self._build()
        features, change = self._tensors(train_data)
        self.inputs, self.targets = Normalizer.for_inputs(features), Normalizer.for_targets(change)
        inputs = self.inputs.normalize(features).float()
        targets = self.targets.normalize(change).float()
        if self.config.linear_skip:
            self._network().set_skip(least_squares(inputs, targets))
        val_inputs = val_targets = None
        if validation is not None:
            val_features, val_change = self._tensors(validation)
            val_inputs = self.inputs.normalize(val_features).float()
            val_targets = self.targets.normalize(val_change).float()
        return FitTensors(inputs, targets, self.targets.weights.float(), val_inputs, val_targets)

    def fit_history(self, history: dict, tensors: FitTensors) -> dict:
        """The fit's history as `fit` returns it; its epochs go to train_log.csv on save."""
        self.train_log = history.pop("log")
        history["n_train"] = int(tensors.inputs.shape[0])
        history["constant_targets"] = [
            self.variables[int(c)] for c, w in zip(self.columns, tensors.weights) if w == 0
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
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model, and its last fit's epochs as train_log.csv beside it (none after a load)."""
        path = super().save(path)
        if getattr(self, "train_log", None):
            write_train_log(path.parent / TRAIN_LOG, self.train_log)
        return path

    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        stats = {"inputs": self.inputs.to_json(), "targets": self.targets.to_json()}
        return stats, dict(self.module.state_dict())

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        self.inputs = Normalizer.from_json(stats["inputs"], self.device)
        self.targets = Normalizer.from_json(stats["targets"], self.device)
        self.module.load_state_dict(tensors, strict=True)


class DirectNeuralModel(NeuralModel):
    """A network whose output is the change of every observation column (mlp, ensemble): it also
    predicts whole horizons in few torch calls (`rollout`, through models.fused)."""

    def _build(self) -> None:
        super()._build()
        self._fused: FusedRollout | None = (
            None  # folded from the fitted weights on first use (a refit rebuilds)
        )

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        super()._restore(stats, tensors)
        self._fused = None

    @torch.no_grad()
    def folded(self) -> FoldedNetwork:
        """The fitted network with its normalisations folded in, as `rollout` computes it (folded on
        first use; a refit or load folds again). Raises ConfigError before the model is fitted."""
        return self._fused_rollout().net

    def _fused_rollout(self) -> FusedRollout:
        if not self.fitted:
            raise ConfigError(f"{self.name}: the model has not been fitted (call fit or load_model)")
        if self._fused is None:
            net = self._network()
            self._fused = FusedRollout(
                fold(
                    list(net.weights),
                    list(net.biases),
                    self.inputs.mean,
                    self.inputs.scale,
                    self.targets.mean,
                    self.targets.scale,
                    self._keep_t,
                    self._angles_t,
                    self.history,
                    net.skip,
                    self.n_actions,
                )
            )
        return self._fused

    @torch.no_grad()
    def rollout(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        member: torch.Tensor | None = None,
        window: torch.Tensor | None = None,
        offset: torch.Tensor | None = None,
        every_member: bool = False,
    ) -> torch.Tensor:
        """(R, T, d) float32 offsets x_t - x0 after each of the T steps of R rows of (R, T, nu) actions
        from the state x0 (d,): the states `predict` iterated from x0 would give, to float32 rounding.

        `member` (R,): the member each row keeps for the whole horizon (TS-inf; each member must get
        the same number of rows); None for a single network. `every_member`: instead, every row through
        each of the E members, (R E, T, d) out with member e's prediction of row r at r E + e (TS-inf
        with one particle per member, without E copies of each row). `window`: the (K, d + 4) or (R, K,
        d + 4) rows before x0 for a model with history (None: no past, as in `predict`). `offset` (d,): a
        constant added to every predicted change (offset-free MPC). Raises ConfigError for an
        ensemble without `member` or `every_member`, uneven members, both, or a per-row window of
        another number of rows than the actions.
        """
        fused = self._fused_rollout()
        d = len(self.variables)
        rows = actions.shape[0]
        if x0.shape != (d,) or actions.ndim != 3 or actions.shape[2] != self.n_actions:
            raise ConfigError(
                f"{self.name}: rollout expects x0 ({d},) and actions (R, T, {self.n_actions}), got "
                f"{tuple(x0.shape)} and {tuple(actions.shape)}"
            )
        if window is not None and window.dim() == 3 and window.shape[0] != rows:
            raise ConfigError(
                f"{self.name}: a window per row needs {rows} rows (one per action row), got {window.shape[0]}"
            )
        x0, actions = x0.to(self.device), actions.to(self.device)
        window = None if window is None else window.to(self.device, torch.float64)
        offset = None if offset is None else offset.to(self.device)
        if every_member and member is not None:
            raise ConfigError(f"{self.name}: rollout takes a member per row or every_member, not both")
        if self.n_members == 1:
            return fused.run(x0, actions, window, blocks=1, offset=offset)
        if every_member:
            return fused.run(x0, actions, window, blocks=self.n_members, offset=offset, shared=True)
        if member is None:
            raise ConfigError(
                f"{self.name}: an ensemble's rollout needs a member per row (TS-inf) or every_member=True"
            )
        member = member.to(self.device)
        order = torch.argsort(member, stable=True)
        counts = torch.bincount(member, minlength=self.n_members)
        if rows % self.n_members or bool((counts != rows // self.n_members).any()):
            raise ConfigError(f"{self.name}: rollout needs the same number of rows for every member")
        if window is not None and window.dim() == 3:
            window = window[order]
        return fused.run(x0, actions[order], window, blocks=self.n_members, offset=offset, destinations=order)
