"""The training loop shared by every network model: minibatch Adam, best validation epoch kept.

Batches are gathered from tensors already on the device by index (faster here than a DataLoader).
Each member of an ensemble walks its own index set (a bootstrap), so one step trains all members.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import torch
from tqdm import tqdm

from mjlearn.core.budgets import FLOAT32, Need, layer_parameters, training_need
from mjlearn.errors import ConfigError, check_positive
from mjlearn.models.base import ModelConfig
from mjlearn.models.features import n_features
from mjlearn.models.train_log import EpochRecord, notify


@dataclass(frozen=True)
class NetworkConfig(ModelConfig):
    """A network and how it is trained (defaults: the paper's Table I)."""

    hidden: int = 100  # units per hidden layer
    layers: int = 2  # hidden layers
    lr: float = 1e-3  # Adam learning rate
    epochs: int = 100  # passes over the training set
    batch_size: int = 256  # transitions per Adam step
    weight_decay: float = 0.0  # L2 penalty in Adam
    invariant_inputs: bool = False  # leave X, Y, Z and yaw out of eq. (15)'s inputs (see neural.INVARIANT)
    # a linear map from the inputs to the learned change beside the layers, started at the least-squares
    # fit, so the network learns what a linear model leaves (mjlearn.models.networks)
    linear_skip: bool = False
    outputs_per_variable: ClassVar[int] = 1  # network outputs per learned column (2: mean, variance)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("hidden", "layers", "epochs", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be a whole number >= 1, got {value!r}")
        check_positive("lr", self.lr)
        check_positive("weight_decay", self.weight_decay, allow_zero=True)

    @property
    def n_members(self) -> int:
        """Networks trained side by side (an ensemble's members)."""
        return 1

    @property
    def units_per_row(self) -> int:
        return self.hidden * self.layers * self.n_members

    def memory_needs(self, n_variables: int, n_channels: int = 0, rows: int | None = None) -> list[Need]:
        """The network's weights, gradients and Adam state and a batch's activations (float32)."""
        n_in = n_features(n_variables, min(n_variables, 3), self.history, n_channels)
        n_out = self.outputs_per_variable * n_variables
        parameters = self.n_members * layer_parameters(n_in, n_out, self.hidden, self.layers)
        return [
            training_need(
                "model hidden x layers x members",
                f"{self.hidden} x {self.layers} x {self.n_members}",
                parameters,
                self.batch_size * self.units_per_row,
                FLOAT32,
                "the network's weights, gradients and Adam state and a batch's activations",
            )
        ]


def train(
    module: torch.nn.Module,
    batch_loss: Callable[[torch.Tensor], torch.Tensor],
    index_sets: torch.Tensor,
    config: NetworkConfig,
    generator: torch.Generator,
    validate: Callable[[], float] | None = None,
    progress: bool = False,
    description: str = "fit",
) -> dict:
    """Train `module` on `batch_loss(indices (E, B))` over `index_sets` (E, n); return the history.

    With `validate` (a loss on held-out data, lower is better) the parameters of the best epoch are
    restored at the end. Each epoch's EpochRecord goes to history["log"] and to the observers of
    `mjlearn.models.train_log.observe_training`.
    """
    params = [p for p in module.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay, fused=True)
    history: dict = {"train_loss": [], "val_loss": [], "log": []}
    best, best_state = math.inf, None
    started = time.perf_counter()
    bar = tqdm(range(config.epochs), desc=description, disable=not progress, leave=False)
    for epoch in bar:
        history["train_loss"].append(
            _epoch(module, batch_loss, index_sets, config.batch_size, optimizer, generator)
        )
        if not math.isfinite(history["train_loss"][-1]):
            raise ConfigError(
                f"{description}: training diverged (loss {history['train_loss'][-1]}); lower lr"
            )
        if validate is not None:
            module.eval()
            with torch.no_grad():
                value = float(validate())
            history["val_loss"].append(value)
            if value < best:
                best, best_state = value, copy.deepcopy(module.state_dict())
            bar.set_postfix(train=f"{history['train_loss'][-1]:.4g}", val=f"{value:.4g}")
        else:
            bar.set_postfix(train=f"{history['train_loss'][-1]:.4g}")
        record = EpochRecord(
            epoch=epoch + 1,
            train_loss=history["train_loss"][-1],
            val_loss=history["val_loss"][-1] if validate is not None else math.nan,
            lr=float(optimizer.param_groups[0]["lr"]),
            seconds=time.perf_counter() - started,
        )
        history["log"].append(record)
        notify(record)
    module.eval()
    if best_state is not None:
        module.load_state_dict(best_state)
        history["best_epoch"] = (
            int(min(range(len(history["val_loss"])), key=history["val_loss"].__getitem__)) + 1
        )
        history["best_val_loss"] = best
    history["final_train_loss"] = history["train_loss"][-1] if history["train_loss"] else math.nan
    return history


def _epoch(
    module: torch.nn.Module,
    batch_loss: Callable[[torch.Tensor], torch.Tensor],
    index_sets: torch.Tensor,
    batch_size: int,
    optimizer: torch.optim.Optimizer,
    generator: torch.Generator,
) -> float:
    """One pass over `index_sets` (E, n) in a fresh random order, each member's own: the mean batch loss."""
    steps = math.ceil(index_sets.shape[1] / batch_size)
    order = torch.argsort(torch.rand(index_sets.shape, generator=generator), dim=1).to(index_sets.device)
    shuffled = torch.gather(index_sets, 1, order)
    total = torch.zeros((), device=index_sets.device)
    module.train()
    for step in range(steps):
        loss = batch_loss(shuffled[:, step * batch_size : (step + 1) * batch_size])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += loss.detach()
    return float(total) / steps
