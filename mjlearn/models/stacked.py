"""Many models in one fit: K networks of one architecture trained as one stacked network.

A study's seeds each fit the same network to their own data. One at a time, each Adam step of a
small network is mostly per-call overhead (autograd, the optimiser, Python); `fit_stacked` trains the K
models as the K members of one `BatchedMLP` (each layer one (K, in, out) tensor, as the ensemble's
members), one batched step for all of them. Each model keeps what it has alone:

- its own data (its rows gathered from its own tensors; a model with fewer rows has fewer steps an
  epoch: past its last one it is masked out and its Adam state stands still),
- its own seed (its initial weights and every epoch's order from its own generator, the draws it
  makes alone), normalisations and linear skip,
- its own Adam (per-model step counts and bias corrections, torch.optim.Adam's update),
- its own validation and best epoch: a model's best weights are kept while the others go on, and
  each gets its best back at the end; a model whose loss diverges stops there and gets its error.

The fitted weights equal each model's fit alone to float32 rounding at the start of a fit; over a
long fit that rounding grows as it does between two machines, so the weights become statistically
indistinguishable rather than equal (tests/test_lockstep_fit.py tests both). Models stack when
`stackable` says so: network models trained by the shared loss (the MLP, the structured model), of
one class, config and input width.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, MjlearnError
from mjlearn.models.networks import BatchedMLP
from mjlearn.models.neural import FitTensors, NeuralModel
from mjlearn.models.train_log import EpochRecord

BETAS = (0.9, 0.999)  # torch.optim.Adam's defaults, as `training.train` uses them
EPS = 1e-8


def stackable(model: object) -> bool:
    """Whether `model` can train in a stacked fit: a single network trained by the shared loss."""
    cls = type(model)
    return (
        isinstance(model, NeuralModel)
        and isinstance(getattr(model, "module", None), BatchedMLP)
        and model.n_members == 1
        and all(getattr(cls, name) is getattr(NeuralModel, name) for name in ("_fit", "_loss", "_forward"))
    )


@dataclass(frozen=True)
class _Stack:
    """The K models' training data padded to one (K, n_max, ...) tensor, with each model's row count."""

    inputs: torch.Tensor  # (K, n_max, f)
    targets: torch.Tensor  # (K, n_max, k)
    weights: torch.Tensor  # (K, 1, k) learned columns
    rows: torch.Tensor  # (K,) each model's training rows
    val_inputs: torch.Tensor  # (K, v_max, f); zero rows for a model without validation
    val_targets: torch.Tensor  # (K, v_max, k)
    val_mask: torch.Tensor  # (K, v_max) 1 on a model's validation rows
    has_val: torch.Tensor  # (K,) bool

    def __post_init__(self) -> None:
        if len({self.inputs.shape[0], self.targets.shape[0], self.rows.shape[0]}) != 1:
            raise ConfigError("stacked fit: every tensor needs one slice per model")


def _pad(tensors: Sequence[torch.Tensor | None], width: int, like: torch.Tensor) -> torch.Tensor:
    """(K, n_max, width) of the tensors, zero rows after each (and for a None)."""
    rows = max([1, *(t.shape[0] for t in tensors if t is not None)])
    out = like.new_zeros(len(tensors), rows, width)
    for k, t in enumerate(tensors):
        if t is not None:
            out[k, : t.shape[0]] = t
    return out


def _stack(tensors: Sequence[FitTensors]) -> _Stack:
    first = tensors[0]
    f, k = first.inputs.shape[1], first.targets.shape[1]
    vals = [t.val_inputs for t in tensors]
    val_mask = _pad([None if v is None else torch.ones(v.shape[0], 1) for v in vals], 1, first.inputs)
    return _Stack(
        inputs=_pad([t.inputs for t in tensors], f, first.inputs),
        targets=_pad([t.targets for t in tensors], k, first.inputs),
        weights=torch.stack([t.weights for t in tensors])[:, None, :],
        rows=torch.tensor([t.inputs.shape[0] for t in tensors]),
        val_inputs=_pad(vals, f, first.inputs),
        val_targets=_pad([t.val_targets for t in tensors], k, first.inputs),
        val_mask=val_mask[..., 0],
        has_val=torch.tensor([v is not None for v in vals]),
    )


def _check(models: Sequence[NeuralModel], trains: Sequence[Dataset], validations: Sequence) -> None:
    if not models or len(models) != len(trains) or len(models) != len(validations):
        raise ConfigError("stacked fit: one training set and one validation (or None) per model, and a model")
    first = models[0]
    for model in models:
        if not stackable(model) or type(model) is not type(first) or model.config != first.config:
            raise ConfigError(
                f"stacked fit: models must be single networks of one class and config, got {model.name}"
            )
        if model.device != first.device:
            raise ConfigError("stacked fit: every model on one device")


def fit_stacked(
    models: Sequence[NeuralModel], trains: Sequence[Dataset], validations: Sequence[Dataset | None]
) -> list[dict | MjlearnError]:
    """Fit model k to trains[k] (validations[k] picking its best epoch) as `model.fit` does, all K in
    one stacked network; each model's history, or the error that stopped it (a diverged loss, data
    it cannot take). Raises ConfigError when the models cannot stack (see `stackable`)."""
    _check(models, trains, validations)
    outcomes: list[dict | MjlearnError | None] = [None] * len(models)
    ready: list[tuple[int, FitTensors]] = []
    for k, (model, train, validation) in enumerate(zip(models, trains, validations)):
        try:
            model._adopt(train)
            tensors = model.fit_tensors(
                model.transitions(train), None if validation is None else model.transitions(validation)
            )
            ready.append((k, tensors))
        except MjlearnError as error:
            outcomes[k] = error
    widths = {t.inputs.shape[1] for _, t in ready}
    if len(widths) > 1:
        raise ConfigError(f"stacked fit: the models' inputs differ in width ({sorted(widths)})")
    if ready:
        fitted = [models[k] for k, _ in ready]
        histories = _train(fitted, _stack([t for _, t in ready]))
        for (k, tensors), model, history in zip(ready, fitted, histories):
            failed = isinstance(history, MjlearnError)
            outcomes[k] = history if failed else _finish(model, trains[k], history, tensors)
    return outcomes  # type: ignore[return-value]


def _finish(model: NeuralModel, train: Dataset, history: dict, tensors: FitTensors) -> dict:
    """What `DynamicsModel.fit` does after `_fit`: the history, the data's robot, fitted."""
    history = model.fit_history(history, tensors)
    model.robot_digest, model.robot_file = train.meta.robot_digest, train.meta.robot_file
    model.fitted = True
    return history


class _StackedAdam:
    """torch.optim.Adam's update (L2 weight decay, as `training.train` configures it) on (K, ...)
    parameters, each model's slice with its own step count: a step moves only the active models."""

    def __init__(self, params: list[torch.nn.Parameter], lr: float, weight_decay: float):
        self.params, self.lr, self.weight_decay = params, lr, weight_decay
        self.means = [torch.zeros_like(p) for p in params]
        self.squares = [torch.zeros_like(p) for p in params]
        self.steps = torch.zeros(params[0].shape[0], dtype=torch.float64)

    @torch.no_grad()
    def step(self, active: torch.Tensor) -> None:
        """One Adam step of the `active` (K,) models; an inactive one's weights and moments are left
        exactly as they were (its rates are zero)."""
        self.steps += active
        t = self.steps.clamp(min=1.0)
        step_size = torch.where(active, self.lr / (1 - BETAS[0] ** t), 0.0).float()
        root = torch.sqrt(1 - BETAS[1] ** t).float()
        on = active.float()
        for p, mean, square in zip(self.params, self.means, self.squares):
            view = (-1,) + (1,) * (p.dim() - 1)
            grad = p.grad if not self.weight_decay else p.grad + self.weight_decay * p
            mean.lerp_(grad, ((1 - BETAS[0]) * on).view(view))
            square.mul_(torch.where(active, BETAS[1], 1.0).view(view))
            square.addcmul_(grad, grad * ((1 - BETAS[1]) * on).view(view))
            p.sub_(step_size.view(view) * mean / (square.sqrt() / root.view(view) + EPS))


def _stacked_network(models: Sequence[NeuralModel]) -> BatchedMLP:
    """One BatchedMLP whose member k is model k's network (its initial weights, skip included)."""
    net = copy.deepcopy(models[0].module)
    own = [dict(m.module.named_parameters()) for m in models]
    with torch.no_grad():
        for name, param in net.named_parameters():
            param.data = torch.cat([o[name].detach() for o in own])
    return net


def _orders(generators: Sequence[torch.Generator], rows: torch.Tensor, width: int):
    """Each model's epoch order, drawn from its generator as `training._epoch` draws it alone, padded
    to `width`: (K, width) indices and (K, width) True on real rows."""
    order = torch.zeros(len(generators), width, dtype=torch.long)
    real = torch.zeros(len(generators), width, dtype=torch.bool)
    for k, (generator, n) in enumerate(zip(generators, rows.tolist())):
        order[k, :n] = torch.argsort(torch.rand((1, n), generator=generator), dim=1)[0]
        real[k, :n] = True
    return order, real


def _losses(output, target, weights, mask) -> torch.Tensor:
    """(K,) each model's masked MSE over its real rows (`neural.masked_mse`, model by model)."""
    per_row = ((output - target) ** 2 * weights).sum(-1) * mask
    return per_row.sum(1) / mask.sum(1).clamp(min=1.0) / weights.sum(-1)[:, 0].clamp(min=1.0)


def _epoch(net: BatchedMLP, stack: _Stack, optimizer: _StackedAdam, generators, alive, batch: int):
    """One pass of every live model over its own data in its own order: (K,) mean batch losses."""
    steps = torch.div(stack.rows + batch - 1, batch, rounding_mode="floor")
    order, real = _orders(generators, stack.rows, int(steps.max()) * batch)
    rows = torch.arange(len(generators))[:, None]
    totals = torch.zeros(len(generators))
    for s in range(int(steps.max())):
        active = alive & (steps > s)
        index, mask = order[:, s * batch : (s + 1) * batch], real[:, s * batch : (s + 1) * batch].float()
        losses = _losses(net(stack.inputs[rows, index]), stack.targets[rows, index], stack.weights, mask)
        for p in optimizer.params:
            p.grad = None
        losses.sum().backward()
        optimizer.step(active)
        totals += torch.where(active, losses.detach(), 0.0)
    return totals / steps


def _train(models: Sequence[NeuralModel], stack: _Stack) -> list[dict | MjlearnError]:
    """The stacked training loop (`training.train`, model by model in one network)."""
    config, count = models[0].config, len(models)
    net = _stacked_network(models)
    params = list(net.parameters())
    optimizer = _StackedAdam(params, config.lr, config.weight_decay)
    generators = [m._generator for m in models]
    alive = torch.ones(count, dtype=torch.bool)
    best, best_params = torch.full((count,), math.inf), [p.detach().clone() for p in params]
    histories: list = [{"train_loss": [], "val_loss": [], "log": []} for _ in models]
    started = time.perf_counter()
    for epoch in range(config.epochs):
        train_loss = _epoch(net, stack, optimizer, generators, alive, config.batch_size)
        for k in torch.nonzero(alive & ~torch.isfinite(train_loss)).flatten().tolist():
            alive[k] = False
            histories[k] = ConfigError(
                f"{models[k].name}: training diverged (loss {float(train_loss[k])}); lower lr"
            )
        with torch.no_grad():
            val = _losses(net(stack.val_inputs), stack.val_targets, stack.weights, stack.val_mask)
            better = alive & stack.has_val & (val < best)
            best = torch.where(better, val, best)
            for p, kept in zip(params, best_params):
                kept.copy_(torch.where(better.view((-1,) + (1,) * (p.dim() - 1)), p, kept))
        seconds = time.perf_counter() - started
        for k, (loss, value) in enumerate(zip(train_loss.tolist(), val.tolist())):
            if alive[k]:
                _record(histories[k], epoch, loss, value if stack.has_val[k] else None, config.lr, seconds)
    with torch.no_grad():
        for p, kept in zip(params, best_params):
            p.copy_(torch.where(stack.has_val.view((-1,) + (1,) * (p.dim() - 1)), kept, p))
    for k, model in enumerate(models):
        if isinstance(histories[k], dict):
            _unstack(net, model, k)
            histories[k] = _summary(histories[k])
    return histories


def _record(history: dict, epoch: int, loss: float, val: float | None, lr: float, seconds: float) -> None:
    history["train_loss"].append(loss)
    if val is not None:
        history["val_loss"].append(val)
    history["log"].append(
        EpochRecord(
            epoch=epoch + 1,
            train_loss=loss,
            val_loss=math.nan if val is None else val,
            lr=lr,
            seconds=seconds,
        )
    )


def _summary(history: dict) -> dict:
    """The keys `training.train` adds after its epochs: the best epoch and loss, the final loss."""
    if history["val_loss"]:
        values = history["val_loss"]
        history["best_epoch"] = int(min(range(len(values)), key=values.__getitem__)) + 1
        history["best_val_loss"] = min(values)
    history["final_train_loss"] = history["train_loss"][-1] if history["train_loss"] else math.nan
    return history


@torch.no_grad()
def _unstack(net: BatchedMLP, model: NeuralModel, k: int) -> None:
    """Model k's slice of the stacked network into the model's own network."""
    stacked = dict(net.named_parameters())
    for name, param in model.module.named_parameters():
        param.copy_(stacked[name][k : k + 1])
    model.module.eval()
