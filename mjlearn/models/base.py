"""The dynamics-model interface: x_{t+1} = x_t + f(x_t, u_t) (eq. 11), batched in torch.

Every model predicts the change of the observation over one control step. The change is computed by
the model (float32 networks, float64 closed forms) and added to x in x's own dtype, because a robot
that moves 1e-5 m per step at 0.5 m altitude loses its motion to float32 rounding. Angle variables
(roll/pitch/yaw) are learned as wrapped differences and wrapped into [-pi, pi) on output.

Every model takes `history=K` (`ModelConfig.history`, default 0): it then sees, beside x_t and u_t,
the window of the K previous observations and actions within the episode (mjlearn.history: the
first K steps of an episode are padded by repeating its first row), passed as `context` (N, K, d + 4).

A saved model is one `torch.save` file holding only tensors and a JSON string, read back with
`weights_only=True`: nothing is unpickled but tensors and plain containers.
"""

from __future__ import annotations

import dataclasses
import json
import os
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

import mjlearn
from mjlearn.data import Dataset
from mjlearn.device import resolve_device
from mjlearn.errors import ConfigError, DatasetError, ModelFileError, UnknownNameError
from mjlearn.fileio import atomic_write
from mjlearn.history import check_history, dataset_windows, pad
from mjlearn.models.features import angle_mask
from mjlearn.state import wrap_angle

FORMAT = "mjlearn.model"
VERSION = 1
MODELS: dict[str, type[DynamicsModel]] = {}  # registry: name -> model class


def register_model(cls: type[DynamicsModel]) -> type[DynamicsModel]:
    """Class decorator adding a model to MODELS under its `name`."""
    MODELS[cls.name] = cls
    return cls


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """What every model's config holds (each model's Config extends it)."""

    history: int = 0  # K: previous (observation, action) rows of the episode fed beside the current ones

    def __post_init__(self) -> None:
        check_history(self.history)


@dataclasses.dataclass(frozen=True)
class Transitions:
    """(x_t, u_t, wrapped x_{t+1} - x_t) of a dataset and each step's history window, float64."""

    x: np.ndarray  # (n, d) observations before the step
    u: np.ndarray  # (n, 4) actions
    dx: np.ndarray  # (n, d) change over the step, angles wrapped
    context: np.ndarray  # (n, K, d + 4) the K rows [x, u] before each step (mjlearn.history)


class DynamicsModel(ABC):
    """A learned one-step model for one robot and one observation set."""

    name: ClassVar[str]  # registry name
    Config: ClassVar[type]  # the model's frozen config dataclass
    n_members: int = 1  # ensemble members (1 except ensembles)
    has_variance: ClassVar[bool] = False  # whether predict_with_variance reports a real variance

    def __init__(self, robot: str, variables: Sequence[str], config=None, seed: int = 0, device: str = "cpu"):
        self.robot = str(robot)
        self.variables = tuple(variables)
        if not self.variables:
            raise ConfigError(f"{self.name}: a model needs at least one observation variable")
        self.config = self.Config() if config is None else config
        self.seed = int(seed)
        self.device = resolve_device(str(device))
        self.angles = angle_mask(self.variables)
        self._angles_t = torch.as_tensor(self.angles, device=self.device)
        self.fitted = False
        self._build()

    # -- what a model implements ---------------------------------------------------------------------
    @abstractmethod
    def _build(self) -> None:
        """Create parameters (called at construction, also before loading)."""

    @abstractmethod
    def _fit(self, train: Transitions, validation: Transitions | None, progress: bool) -> dict:
        """Fit to training transitions; return the history/metrics."""

    @abstractmethod
    def _delta(
        self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None, context: torch.Tensor
    ) -> torch.Tensor:
        """(N, d) change of x over one control step (angles as wrapped differences); `context` is the
        (N, K, d + 4) history window (K = `history`, possibly 0)."""

    def _delta_variance(
        self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean change and its variance; deterministic models have zero variance."""
        delta = self._delta(x, u, None, context)
        return delta, torch.zeros_like(delta)

    @abstractmethod
    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        """(JSON-able statistics, tensors) that, with the config, reproduce the fitted model."""

    @abstractmethod
    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        """Inverse of `_state`."""

    # -- the interface -------------------------------------------------------------------------------
    @property
    def history(self) -> int:
        """K: past (observation, action) rows the model sees beside the current ones."""
        return self.config.history

    def fit(self, train: Dataset, validation: Dataset | None = None, progress: bool = False) -> dict:
        """Fit to a dataset's observation transitions (validation picks the best epoch where it applies)."""
        history = self._fit(
            self.transitions(train), None if validation is None else self.transitions(validation), progress
        )
        self.fitted = True
        return history

    @torch.no_grad()
    def predict(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, d) states and (N, 4) actions -> (N, d) next states, in x's dtype.

        `context`: the (N, K, d + 4) history window of each row (mjlearn.history), for a model with
        history K > 0; None is a step with no past (an episode's first), padded by repeating (x, u).
        """
        return self.predict_differentiable(x, u, member, context)

    def predict_differentiable(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """`predict` with autograd kept: gradients flow from the next state back to x, u (and the
        context), so a policy can be trained by gradient through the learned model (its parameters are
        left as they are)."""
        x, u, context = self._check(x, u, context)
        if member is not None:
            member = torch.as_tensor(member, device=self.device).long()
            if member.shape != x.shape[:1] or member.min() < 0 or member.max() >= self.n_members:
                raise ConfigError(
                    f"{self.name}: member must be (N,) = ({x.shape[0]},) indices in [0, {self.n_members}), "
                    f"got shape {tuple(member.shape)}"
                )
        return self._step(x, self._delta(x, u, member, context))

    @torch.no_grad()
    def predict_with_variance(
        self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean next state and the variance of the next state, both (N, d); `context` as in `predict`."""
        x, u, context = self._check(x, u, context)
        delta, variance = self._delta_variance(x, u, context)
        return self._step(x, delta), variance.to(x.dtype)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model atomically to one file; returns the path."""
        if not self.fitted:
            raise ConfigError(f"{self.name}: fit the model before saving it")
        stats, tensors = self._state()
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "model": self.name,
            "config": dataclasses.asdict(self.config),
            "robot": self.robot,
            "variables": list(self.variables),
            "seed": self.seed,
            "stats": stats,
            "mjlearn_version": mjlearn.__version__,
        }
        payload = {"metadata": json.dumps(meta), "tensors": {k: v.detach().cpu() for k, v in tensors.items()}}
        path = Path(path)
        with atomic_write(path) as handle:
            torch.save(payload, handle)
        return path

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        robot: str | None = None,
        variables: Sequence[str] | None = None,
        device: str = "cpu",
    ) -> DynamicsModel:
        """Read a saved model, refusing corrupt or foreign files and other robots or observation sets."""
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(
                f"model file {str(path)!r} does not exist: expected a model.pt made by mjlearn train"
            )
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
            meta = json.loads(payload["metadata"])
            tensors = dict(payload["tensors"])
        except Exception as error:  # torch raises many kinds for truncated or foreign files
            raise ModelFileError(
                f"{path.name} is not a readable mjlearn model (truncated, corrupt or foreign: "
                f"{type(error).__name__}: {' '.join(str(error).split())[:200]})"
            ) from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ModelFileError(f"{path.name} is not an mjlearn model file")
        if meta.get("version") != VERSION:
            raise ModelFileError(
                f"{path.name} has model format version {meta.get('version')!r}; this mjlearn reads {VERSION}"
            )
        if robot is not None and meta["robot"] != robot:
            raise ModelFileError(f"{path.name} was trained for robot {meta['robot']!r}, not {robot!r}")
        if variables is not None and tuple(meta["variables"]) != tuple(variables):
            raise ModelFileError(
                f"{path.name} was trained on observations {meta['variables']}, not {list(variables)}"
            )
        if meta["model"] not in MODELS:
            raise ModelFileError(
                f"{path.name} holds an unknown model {meta['model']!r} (known: {sorted(MODELS)})"
            )
        model_cls = MODELS[meta["model"]]
        if cls is not DynamicsModel and not issubclass(model_cls, cls):
            raise ModelFileError(f"{path.name} holds a {meta['model']!r} model, not a {cls.name!r} model")
        config = config_from_dict(model_cls, meta["config"])
        model = model_cls(meta["robot"], meta["variables"], config, seed=meta["seed"], device=device)
        try:
            model._restore(meta["stats"], {k: v.to(model.device) for k, v in tensors.items()})
        except (KeyError, RuntimeError, ValueError, TypeError) as error:
            raise ModelFileError(
                f"{path.name}: stored parameters do not fit a {meta['model']!r} model ({error})"
            ) from None
        model.fitted = True
        return model

    # -- shared mechanics ----------------------------------------------------------------------------
    def transitions(self, data: Dataset) -> Transitions:
        """The dataset's observation transitions, checked against this model's robot and variables."""
        if data.robot and data.robot != self.robot:
            raise DatasetError(
                f"{self.name} model is for robot {self.robot!r}; the data is for {data.robot!r}"
            )
        if tuple(data.variables) != self.variables:
            raise DatasetError(
                f"{self.name} model is for observations {list(self.variables)}; the data has {list(data.variables)}"
            )
        if data.n_transitions == 0:
            raise DatasetError(f"{self.name}: the dataset holds no transitions")
        x, u, x_next = data.transitions("observations")
        dx = x_next - x
        dx[:, self.angles] = wrap_angle(dx[:, self.angles])
        return Transitions(
            x=np.asarray(x, np.float64),
            u=np.asarray(u, np.float64),
            dx=dx.astype(np.float64),
            context=dataset_windows(data, self.history).astype(np.float64),
        )

    def _check(self, x, u, context=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if not self.fitted:
            raise ConfigError(f"{self.name}: the model has not been fitted (call fit or load_model)")
        x = torch.as_tensor(x, device=self.device)
        if not x.is_floating_point():
            x = x.double()
        u = torch.as_tensor(u, device=self.device, dtype=x.dtype)
        d = len(self.variables)
        if x.ndim != 2 or x.shape[1] != d or u.shape != (x.shape[0], 4):
            raise ConfigError(
                f"{self.name}: expected x of shape (N, {d}) and u of shape (N, 4), "
                f"got {tuple(x.shape)} and {tuple(u.shape)}"
            )
        if context is None:
            return x, u, pad(x, u, self.history)
        context = torch.as_tensor(context, device=self.device, dtype=x.dtype)
        if context.shape != (x.shape[0], self.history, d + 4):
            raise ConfigError(
                f"{self.name}: expected a history window of shape (N, {self.history}, {d + 4}) = "
                f"(rows, history, observation + action columns), got {tuple(context.shape)}"
            )
        return x, u, context

    def _step(self, x: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        x_next = x + delta.to(x.dtype)
        x_next[:, self._angles_t] = wrap_angle(x_next[:, self._angles_t])
        return x_next


def config_from_dict(model_cls: type[DynamicsModel], values: dict):
    """The model's config with `values` replacing defaults; unknown fields are a clear error."""
    fields = {f.name: f for f in dataclasses.fields(model_cls.Config)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"model {model_cls.name!r} has no option(s) {', '.join(unknown)}: expected some of {', '.join(fields)}"
        )
    return dataclasses.replace(model_cls.Config(), **values)  # __post_init__ validates


def model_class(name: str) -> type[DynamicsModel]:
    """The registered model class called `name`."""
    if name not in MODELS:
        raise UnknownNameError("model", name, MODELS)
    return MODELS[name]
