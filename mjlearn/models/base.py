"""The dynamics-model interface: x_{t+1} = x_t + f(x_t, u_t) (eq. 11), batched in torch.

Every model predicts the change of the observation over one control step. The change is computed by
the model (float32 networks, float64 closed forms) and added to x in x's own dtype, because a robot
that moves 1e-5 m per step at 0.5 m altitude loses its motion to float32 rounding. Angle variables
(roll/pitch/yaw) are learned as wrapped differences and wrapped into [-pi, pi) on output.

Every model takes `history=K` (`ModelConfig.history`, default 0): it then sees, beside x_t and u_t,
the window of the K previous observations and actions within the episode (mjlearn.data.history: the
first K steps of an episode are padded by repeating its first row), passed as `context` (N, K, d + 4).
On a robot whose decisions act later (`control_latency`), `action_delay=L` makes a model learn each step
from the action that acted in it, not the one decided then (`Dataset.acting`): a decision then changes
the model's next prediction only through the motors, not through a pipeline the model cannot see.

A model may also take named channels of the data as inputs (an imported log's step duration `dt`
or battery voltage `vbat`): they enter beside the current actions, so `_delta` sees u as (N, 4 + k)
(the history window's rows hold actions only). In closed loop, where nobody measures them,
`predict` holds them at their training medians. A model records the unit of the actions it was
trained on: thrusts in newtons, or a log's PWM commands.

A saved model is one `torch.save` file holding only tensors and a JSON string, read back with
`weights_only=True`: nothing is unpickled but tensors and plain containers. Loading trusts nothing it
has not checked: the metadata's keys and types, the size of the model it describes against the
tensors the file really holds (measured on torch's "meta" device, so an absurd size allocates
nothing), parameters of float32 or float64 only and finite, and the robot: its name (never a path)
and MJCF digest (a model records the digest of the data it was fitted on; `mjlearn.robots.digest`).
"""

from __future__ import annotations

import dataclasses
import os
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

import mjlearn
from mjlearn.core.budgets import Need, check_sizes
from mjlearn.core.device import resolve_device
from mjlearn.core.fileio import (
    atomic_write,
    check_described_size,
    check_metadata,
    dumps,
    missing_input,
    read_tagged_torch_file,
)
from mjlearn.data import Dataset
from mjlearn.data.history import check_history, dataset_windows, pad, shift
from mjlearn.data.meta import NEWTONS
from mjlearn.errors import (
    ConfigError,
    DatasetError,
    MjlearnError,
    ModelFileError,
    UnknownNameError,
    check_steps,
)
from mjlearn.models.features import angle_mask
from mjlearn.robots.digest import RobotIdentity
from mjlearn.robots.state import wrap_angle

FORMAT = "mjlearn.model"
VERSION = 1
# What a model file's metadata must hold, and of which type (robot_digest/robot_file: optional).
_META_KINDS = {"model": str, "config": dict, "robot": str, "variables": list, "seed": int, "stats": dict}
MODELS: dict[str, type[DynamicsModel]] = {}  # registry: name -> model class


def register_model(cls: type[DynamicsModel]) -> type[DynamicsModel]:
    """Class decorator adding a model to MODELS under its `name`."""
    MODELS[cls.name] = cls
    return cls


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """What every model's config holds (each model's Config extends it)."""

    history: int = 0  # K: previous (observation, action) rows of the episode fed beside the current ones
    # control steps from a decision to the step it acts in on the data's robot (its control_latency):
    # the model learns each step from the action that acted in it (Dataset.acting), and MPC on it
    # plans after the actions already on their way (mjlearn.mpc.dynamics.delay); 0: the decided actions
    action_delay: int = 0

    def __post_init__(self) -> None:
        check_history(self.history)
        check_steps("action_delay", self.action_delay)
        check_sizes(self, "model")  # every count of every model's config (width, depth, members, ...)

    def memory_needs(self, n_variables: int, n_channels: int = 0, rows: int | None = None) -> list[Need]:
        """What fitting this model to `n_variables` observations (and `rows` transitions, where known)
        holds in memory at once (mjlearn.core.budgets); nothing worth counting for closed forms and physics."""
        return []

    @property
    def units_per_row(self) -> int:
        """Network units the model evaluates per predicted row and step (0 without a network)."""
        return 0


@dataclasses.dataclass(frozen=True)
class Transitions:
    """(x_t, u_t, wrapped x_{t+1} - x_t) of a dataset and each step's history window, float64."""

    x: np.ndarray  # (n, d) observations before the step
    u: np.ndarray  # (n, 4 + k) actions, then the k channels the model takes
    dx: np.ndarray  # (n, d) change over the step, angles wrapped
    context: np.ndarray  # (n, K, d + 4) the K rows [x, u] before each step (mjlearn.data.history)


class DynamicsModel(ABC):
    """A learned one-step model for one robot and one observation set."""

    name: ClassVar[str]  # registry name
    Config: ClassVar[type]  # the model's frozen config dataclass
    n_members: int = 1  # ensemble members (1 except ensembles)
    has_variance: ClassVar[bool] = False  # whether predict_with_variance reports a real variance
    seeded: ClassVar[bool] = True  # whether the seed changes the fit (False: closed forms, physics)

    def __init__(
        self,
        robot: str,
        variables: Sequence[str],
        config=None,
        seed: int = 0,
        device: str = "cpu",
        channels: Sequence[str] = (),
        actions: int = 4,
    ):
        """`actions`: the robot's actuators (the width of u); `fit` takes it from the data."""
        self.robot = str(robot)
        self.variables = tuple(variables)
        if not self.variables:
            raise ConfigError(f"{self.name}: a model needs at least one observation variable")
        self.channels = tuple(channels)  # data channels taken as inputs beside the actions
        if len(set(self.channels)) != len(self.channels):
            raise ConfigError(f"{self.name}: channels must not repeat, got {list(self.channels)}")
        self.n_actions = int(actions)  # actuators: the width of the actions (the robot's nu)
        self.n_inputs = self.n_actions + len(self.channels)  # width of the u that _delta sees
        self.channel_defaults = torch.zeros(len(self.channels), dtype=torch.float64)  # training medians
        self.action_unit = NEWTONS  # the unit of the actions it was trained on (set by fit)
        self.action_range: tuple[float, float] | None = None
        self.config = self.Config() if config is None else config
        self.seed = int(seed)
        # "meta": shapes only, nothing allocated (load sizes a file's model that way before building it)
        self.device = torch.device("meta") if str(device) == "meta" else resolve_device(str(device))
        self.robot_digest = ""  # the MJCF digest of the data it was fitted on ("" until fitted)
        self.robot_file = ""  # the MJCF file of that data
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

    @property
    def action_delay(self) -> int:
        """Control steps between a decided action and the step it acts in, as the model was fitted."""
        return self.config.action_delay

    def aligned(self, data: Dataset) -> Dataset:
        """The data as the model learns them: each step with the action that acted in it
        (`Dataset.acting` by `action_delay`; the data as they are for a delay of 0)."""
        return data.acting(self.action_delay)

    def fit(self, train: Dataset, validation: Dataset | None = None, progress: bool = False) -> dict:
        """Fit to a dataset's observation transitions (validation picks the best epoch where it applies)."""
        self._adopt(train)
        history = self._fit(
            self.transitions(train), None if validation is None else self.transitions(validation), progress
        )
        self.robot_digest, self.robot_file = train.meta.robot_digest, train.meta.robot_file
        self.fitted = True
        return history

    def _adopt(self, train: Dataset) -> None:
        """Take the training data's action count (rebuilding the model for another width), action unit
        and the channels' typical values."""
        width = int(train.actions.shape[1])
        if width != self.n_actions:
            self.n_actions, self.n_inputs = width, width + len(self.channels)
            self._build()
        self.action_unit = train.meta.action_unit
        self.action_range = train.meta.action_range
        channels = self._channel_rows(train)
        if channels.shape[0]:
            self.channel_defaults = torch.as_tensor(np.median(channels, axis=0), dtype=torch.float64)

    @torch.no_grad()
    def predict(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
        channels: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, d) states and (N, nu) actions -> (N, d) next states, in x's dtype.

        `context`: the (N, K, d + 4) history window of each row (mjlearn.data.history), for a model with
        history K > 0; None is a step with no past (an episode's first), padded by repeating (x, u).
        `channels` (N, k): the values of the channels the model takes (default: their training medians).
        """
        return self.predict_differentiable(x, u, member, context, channels)

    def predict_differentiable(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
        channels: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """`predict` with autograd kept: gradients flow from the next state back to x, u (and the
        context), so a policy can be trained by gradient through the learned model (its parameters are
        left as they are)."""
        x, u, context = self._check(x, u, context, channels)
        return self._step(x, self._delta(x, u, self._member(member, x), context))

    def _member(self, member, x: torch.Tensor) -> torch.Tensor | None:
        """The (N,) member indices as a tensor; ConfigError for another shape or an index out of range."""
        if member is None:
            return None
        member = torch.as_tensor(member, device=self.device).long()
        if member.shape != x.shape[:1] or member.min() < 0 or member.max() >= self.n_members:
            raise ConfigError(
                f"{self.name}: member must be (N,) = ({x.shape[0]},) indices in [0, {self.n_members}), "
                f"got shape {tuple(member.shape)}"
            )
        return member

    @torch.no_grad()
    def open_loop(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        member: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
        channels: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, T + 1, d) states predicted from (N, d) starts along (N, T, nu) actions, the starts
        included, in x0's dtype: `predict` iterated. `context`: the starts' (N, K, d + nu) windows
        (None: no past), shifted through the predictions; `channels` (N, T, k): each step's (None: the
        training medians). What one step hands the next beyond the predicted row (the physics model's
        motor activations, `_carried_delta`) is carried along, not restarted at every step."""
        x = torch.as_tensor(x0, device=self.device)
        actions = torch.as_tensor(actions, device=self.device, dtype=x.dtype)
        member = self._member(member, x)
        states, carry = [x], None
        for t in range(actions.shape[1]):
            step = None if channels is None else channels[:, t]
            x, u, context = self._check(x, actions[:, t], context, step)
            delta, carry = self._carried_delta(x, u, member, context, carry)
            if self.history:
                context = shift(context, x, actions[:, t])
            x = self._step(x, delta)
            states.append(x)
        return torch.stack(states, 1)

    def _carried_delta(
        self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None, context: torch.Tensor, carry
    ) -> tuple[torch.Tensor, object]:
        """`_delta` in an open-loop rollout, with what the step before handed on (None at the first
        step): (change, what to hand the next step). A model whose change is a function of the row and
        its window alone hands on nothing."""
        return self._delta(x, u, member, context), None

    @torch.no_grad()
    def predict_with_variance(
        self,
        x: torch.Tensor,
        u: torch.Tensor,
        context: torch.Tensor | None = None,
        channels: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean next state and the variance of the next state, both (N, d); `context` and `channels`
        as in `predict`."""
        x, u, context = self._check(x, u, context, channels)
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
            "robot_digest": self.robot_digest,
            "robot_file": self.robot_file,
            "variables": list(self.variables),
            "seed": self.seed,
            "channels": list(self.channels),
            "actions": self.n_actions,
            "channel_defaults": self.channel_defaults.tolist(),
            "action_unit": self.action_unit,
            "action_range": None if self.action_range is None else list(self.action_range),
            "stats": stats,
            "mjlearn_version": mjlearn.__version__,
        }
        payload = {"metadata": dumps(meta), "tensors": {k: v.detach().cpu() for k, v in tensors.items()}}
        path = Path(path)
        with atomic_write(path) as handle:
            torch.save(payload, handle)
        return path

    @property
    def robot_identity(self) -> RobotIdentity:
        """The robot the model was fitted for (name, MJCF digest, file)."""
        return RobotIdentity(self.robot, self.robot_digest, self.robot_file)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        robot: str | RobotIdentity | None = None,
        variables: Sequence[str] | None = None,
        device: str = "cpu",
    ) -> DynamicsModel:
        """Read a saved model, refusing corrupt, hostile or foreign files and other robots or observation
        sets. `robot` is a name, or a RobotIdentity (`Robot.identity`, `DatasetMeta.robot_identity`)
        whose MJCF digest must match as well. Raises ModelFileError."""
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(
                f"model file {str(path)!r} {missing_input(path)}: expected a model.pt made by mjlearn train"
            )
        meta, tensors = read_tagged_torch_file(path, ModelFileError, "model", FORMAT, VERSION)
        _check_meta(path, meta)
        made_on = _check_made_for(path, meta, robot, variables)
        model_cls = cls._stored_class(path, meta["model"])
        try:
            config = config_from_dict(model_cls, meta["config"])
        except (ConfigError, TypeError, ValueError) as error:
            raise ModelFileError(f"{path.name}: its model config is not valid ({error})") from None
        _check_size(path, model_cls, meta, config, tensors)
        channels = tuple(meta.get("channels", ()))
        model = model_cls(
            meta["robot"],
            meta["variables"],
            config,
            seed=meta["seed"],
            device=device,
            channels=channels,
            actions=int(meta.get("actions", 4)),  # files from before any robot had other than four
        )
        model.action_unit = meta.get("action_unit", NEWTONS)
        model.action_range = None if meta.get("action_range") is None else tuple(meta["action_range"])
        try:
            defaults = torch.tensor(meta.get("channel_defaults", []), dtype=torch.float64)
            if defaults.shape != (len(channels),):
                raise ValueError(f"{len(defaults)} channel defaults for {len(channels)} channels")
            model.channel_defaults = defaults
            model._restore(meta["stats"], {k: v.to(model.device) for k, v in tensors.items()})
        except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as error:
            raise ModelFileError(
                f"{path.name}: stored parameters do not fit a {meta['model']!r} model ({error})"
            ) from None
        model.robot_digest, model.robot_file = made_on.digest, made_on.file
        model.fitted = True
        return model

    @classmethod
    def _stored_class(cls, path: Path, name: str) -> type[DynamicsModel]:
        """The model class a file names, refusing an unknown one or, loaded through a subclass, another."""
        if name not in MODELS:
            raise ModelFileError(f"{path.name} holds an unknown model {name!r} (known: {sorted(MODELS)})")
        model_cls = MODELS[name]
        if cls is not DynamicsModel and not issubclass(model_cls, cls):
            raise ModelFileError(f"{path.name} holds a {name!r} model, not a {cls.name!r} model")
        return model_cls

    # -- shared mechanics ----------------------------------------------------------------------------
    def transitions(self, data: Dataset) -> Transitions:
        """The dataset's observation transitions, checked against this model's robot (name and MJCF
        digest) and variables."""
        if data.robot and data.robot != self.robot:
            raise DatasetError(
                f"{self.name} model is for robot {self.robot!r}; the data is for {data.robot!r}"
            )
        if data.robot:
            self.robot_identity.check(
                data.meta.robot_identity, f"the data for this {self.name} model", DatasetError
            )
        if tuple(data.variables) != self.variables:
            raise DatasetError(
                f"{self.name} model is for observations {list(self.variables)}; the data has {list(data.variables)}"
            )
        data = self.aligned(data)
        if data.n_transitions == 0:
            raise DatasetError(f"{self.name}: the dataset holds no transitions")
        x, u, x_next = data.transitions("observations")
        dx = x_next - x
        dx[:, self.angles] = wrap_angle(dx[:, self.angles])
        inputs = np.concatenate([u, self._channel_rows(data)], axis=1)
        return Transitions(
            x=np.asarray(x, np.float64),
            u=inputs.astype(np.float64),
            dx=dx.astype(np.float64),
            context=dataset_windows(data, self.history).astype(np.float64),
        )

    def _channel_rows(self, data: Dataset) -> np.ndarray:
        """(n, k) values of this model's channels at each transition's start."""
        missing = [c for c in self.channels if c not in data.meta.channels]
        if missing:
            raise DatasetError(
                f"{self.name} model takes channel(s) {missing} as input; the data has "
                f"{list(data.meta.channels) or 'no channels'}"
            )
        columns = [data.meta.channels.index(c) for c in self.channels]
        return data.transition_channels()[:, columns]

    def _check(self, x, u, context=None, channels=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """x as given, u with the channels appended (their defaults when not given), and the window."""
        if not self.fitted:
            raise ConfigError(f"{self.name}: the model has not been fitted (call fit or load_model)")
        x = torch.as_tensor(x, device=self.device)
        if not x.is_floating_point():
            x = x.double()
        u = torch.as_tensor(u, device=self.device, dtype=x.dtype)
        d = len(self.variables)
        a = self.n_actions
        if x.ndim != 2 or x.shape[1] != d or u.shape != (x.shape[0], a):
            raise ConfigError(
                f"{self.name}: expected x of shape (N, {d}) and u of shape (N, {a}), "
                f"got {tuple(x.shape)} and {tuple(u.shape)}"
            )
        if context is None:
            context = pad(x, u, self.history)
        context = torch.as_tensor(context, device=self.device, dtype=x.dtype)
        if context.shape != (x.shape[0], self.history, d + a):
            raise ConfigError(
                f"{self.name}: expected a history window of shape (N, {self.history}, {d + a}) = "
                f"(rows, history, observation + action columns), got {tuple(context.shape)}"
            )
        k = len(self.channels)
        if k == 0:
            return x, u, context
        if channels is None:
            channels = self.channel_defaults.to(self.device, x.dtype).expand(x.shape[0], k)
        channels = torch.as_tensor(channels, device=self.device, dtype=x.dtype)
        if channels.shape != (x.shape[0], k):
            raise ConfigError(
                f"{self.name}: expected channels {list(self.channels)} of shape (N, {k}), "
                f"got {tuple(channels.shape)}"
            )
        return x, torch.cat([u, channels], dim=1), context

    def _step(self, x: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        x_next = x + delta.to(x.dtype)
        x_next[:, self._angles_t] = wrap_angle(x_next[:, self._angles_t])
        return x_next


def _check_made_for(
    path: Path, meta: dict, robot: str | RobotIdentity | None, variables: Sequence[str] | None
) -> RobotIdentity:
    """The robot a model file was fitted for, refusing (ModelFileError) one other than `robot` or
    observations other than `variables` (None: any)."""
    made_on = RobotIdentity(meta["robot"], meta.get("robot_digest", ""), meta.get("robot_file", ""))
    if robot is not None:
        wanted = robot if isinstance(robot, RobotIdentity) else RobotIdentity(str(robot))
        wanted.check(made_on, path.name, ModelFileError)
    if variables is not None and tuple(meta["variables"]) != tuple(variables):
        raise ModelFileError(
            f"{path.name} was trained on observations {meta['variables']}, not {list(variables)}"
        )
    return made_on


def _check_meta(path: Path, meta: dict) -> None:
    """Every key a model file needs, of the right type (its tensors: `read_tagged_torch_file`).
    Raises ModelFileError."""
    check_metadata(path, meta, _META_KINDS, ModelFileError, "model")
    for key in ("robot_digest", "robot_file"):
        if not isinstance(meta.get(key, ""), str):
            raise ModelFileError(f"{path.name}: model metadata {key!r} must be a string")


def _check_size(path: Path, model_cls, meta: dict, config, tensors: dict) -> None:
    """Refuse metadata describing a model far larger than the tensors stored (`check_described_size`).
    Raises ModelFileError."""

    def build():
        return model_cls(meta["robot"], meta["variables"], config, seed=meta["seed"], device="meta")

    try:
        check_described_size(path, ModelFileError, f"{meta['model']!r} model", build, tensors)
    except ModelFileError:
        raise
    except MjlearnError as error:
        raise ModelFileError(f"{path.name}: its metadata does not describe a valid model ({error})") from None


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
