"""Learned policies (section IV.B): a small network from what the robot observes to its four thrusts.

After the dynamics model is fitted, "a second round of learning" trains a policy on it
(`mjlearn.policies`: distilled from the MPC, or by gradient through the model). A policy is a
controller like any other (`reset`, `act`), and it decides in microseconds where sampling MPC takes
milliseconds, so it can run on the robot's own clock (the Ionocraft's control step is 1 ms).

The map is u = clip(hover + scale * (W f + b + MLP(f))), with f the normalised features below and
scale the robot's exploration sigma: the linear part alone can be an LQR-like law, the tanh MLP
bends it, and at initialisation (W and the MLP's output layer zero) the policy commands hover.
Features are the observation's offsets from the hover target (angles wrapped). With `heading_frame`
(default) they are invariant to heading, as the dynamics are: the x-y offset is rotated into the
frame of the robot's yaw, and yaw itself is left out for a robot that cannot turn it (the Ionocraft's
yaw drifts freely). A policy for a tracking task (`reference_steps`) measures the position offsets
from the reference's current point instead, and reads the reference ahead too: the points it holds
`reference_steps` control steps on, relative to the robot (in the heading frame with it), as the
observation's `reference` gives them. `act` runs on numpy copies of the weights: for a network this small a torch call
per layer costs more than the arithmetic.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from mjlearn.core.budgets import check_sizes, layer_parameters
from mjlearn.errors import ConfigError
from mjlearn.robots import Robot
from mjlearn.robots.state import ANGLE_NAMES, wrap_angle
from mjlearn.sim.loop import REFERENCE, observation_key

POLICY_KINDS = ("distill", "bptt")  # how a policy was trained (mjlearn.policies)
_SCALE_FLOOR = 1e-12  # a feature whose spread is below this is not rescaled


@dataclass(frozen=True)
class PolicyConfig:
    """The policy network (the same for every way of training it)."""

    hidden: int = 32  # units per hidden layer of the MLP part
    layers: int = 1  # hidden tanh layers of the MLP part (0: the linear part alone)
    heading_frame: bool = True  # heading-invariant features (see the module docstring)

    def __post_init__(self) -> None:
        for name, lowest in (("hidden", 1), ("layers", 0)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
                raise ConfigError(f"policy {name} must be a whole number >= {lowest}, got {value!r}")
        if not isinstance(self.heading_frame, bool):
            raise ConfigError(f"policy heading_frame must be true or false, got {self.heading_frame!r}")
        check_sizes(self, "policy")

    def parameters(self, n_features: int) -> int:
        """Weights and biases of the network on `n_features` features: the linear part and the MLP."""
        mlp = layer_parameters(n_features, 4, self.hidden, self.layers) if self.layers else 0
        return 4 * (n_features + 1) + mlp

    @property
    def field(self) -> str:
        """The network's size as a budget names it ("policy hidden x layers = 32 x 1")."""
        return f"policy hidden x layers = {self.hidden} x {self.layers}"


class PolicyFeatures:
    """Observation (d,) or (N, d) -> features (k,) or (N, k): offsets from the target, in numpy or torch.

    Features keep the observation's order; with the heading frame, x and y become the offsets along
    and across the robot's heading ("x_heading", "y_heading"). With `reference_steps` the observation
    comes with its reference ((H + 1, 3) or (N, H + 1, 3) world points, now and at the next H control
    steps): position offsets are taken from its row 0, and each row k of `reference_steps` adds the
    point minus the robot's position ("ref{k}_x", ...; in the heading frame like x and y).
    """

    def __init__(
        self,
        robot: Robot,
        variables: Sequence[str],
        target: Sequence[float],
        heading_frame: bool,
        reference_steps: Sequence[int] = (),
    ):
        """Raises ConfigError for reference steps that are not whole numbers >= 1 or observations
        without the position (x, y, z) to measure a reference from."""
        self.variables = tuple(variables)
        self.reference_steps = check_reference_steps(reference_steps, self.variables)
        reference = dict(zip(("x", "y", "z"), (float(v) for v in target)))
        self.reference = np.array([reference.get(v, 0.0) for v in self.variables])
        self.angles = np.array([i for i, v in enumerate(self.variables) if v in ANGLE_NAMES], dtype=int)
        self.rotate = heading_frame and {"x", "y", "yaw"} <= set(self.variables)
        index = self.variables.index
        self._xy = (index("x"), index("y"), index("yaw")) if self.rotate else None
        dropped = {"yaw"} if heading_frame and not robot.has_yaw_authority else set()
        self.keep = np.array([i for i, v in enumerate(self.variables) if v not in dropped], dtype=int)
        renamed = {"x": "x_heading", "y": "y_heading"} if self.rotate else {}
        self.names = tuple(renamed.get(self.variables[i], self.variables[i]) for i in self.keep)
        axes = ("x_heading", "y_heading", "z") if self.rotate else ("x", "y", "z")
        self.names += tuple(f"ref{k}_{axis}" for k in self.reference_steps for axis in axes)
        self._position = [self.variables.index(v) for v in ("x", "y", "z")] if self.reference_steps else []
        self._torch: dict[torch.device, tuple[torch.Tensor, ...]] = {}
        self._lists = (self.reference.tolist(), self.angles.tolist(), self.keep.tolist())

    @property
    def size(self) -> int:
        return len(self.names)

    def _points(self, reference, like) -> np.ndarray | torch.Tensor:
        """The reference's rows 0 and `reference_steps`, (..., 1 + s, 3), checked against the shape
        of the observations `like`. Raises ConfigError for a missing or misshapen reference."""
        if reference is None:
            raise ConfigError(
                "this policy tracks a reference (it was trained on a tracking task): give it the "
                "observation's reference"
            )
        rows = (0, *self.reference_steps)
        shape = tuple(reference.shape)
        if len(shape) != len(like.shape) + 1 or shape[:-2] != tuple(like.shape[:-1]) or shape[-1] != 3:
            raise ConfigError(
                f"a reference must be (..., H + 1, 3) beside observations {tuple(like.shape)}, got {shape}"
            )
        if shape[-2] <= rows[-1]:
            raise ConfigError(
                f"the policy reads the reference {rows[-1]} steps ahead; it holds {shape[-2] - 1}"
            )
        return reference[..., list(rows), :]

    def one(self, x: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """One observation (d,) -> features (k,), in Python floats: for d ~ 12 that is several times
        faster than numpy's per-call overhead (the flight's per-step path). `reference`: (H + 1, 3),
        for a policy with reference steps."""
        if self.reference_steps:
            return self.numpy(x, reference)
        values = np.asarray(x, dtype=np.float64).tolist()
        reference, angles, keep = self._lists
        offsets = [v - r for v, r in zip(values, reference)]
        for i in angles:
            offsets[i] = wrap_angle(offsets[i])
        if self.rotate:
            ix, iy, iyaw = self._xy
            cos, sin = math.cos(values[iyaw]), math.sin(values[iyaw])
            px, py = offsets[ix], offsets[iy]
            offsets[ix], offsets[iy] = cos * px + sin * py, cos * py - sin * px
        return np.array([offsets[i] for i in keep])

    def numpy(self, x: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """(d,) or (N, d) observations (and their (..., H + 1, 3) reference, for a policy with reference
        steps) -> features, float64."""
        x = np.asarray(x, dtype=np.float64)
        offsets = x - self.reference
        ahead = None
        if self.reference_steps:
            points = self._points(np.asarray(reference, dtype=np.float64), x)
            offsets[..., self._position] = x[..., self._position] - points[..., 0, :]
            ahead = points[..., 1:, :] - x[..., None, self._position]
        offsets[..., self.angles] = wrap_angle(offsets[..., self.angles])
        if self.rotate:
            ix, iy, iyaw = self._xy
            cos, sin = np.cos(x[..., iyaw]), np.sin(x[..., iyaw])
            px, py = offsets[..., ix], offsets[..., iy]
            offsets[..., ix], offsets[..., iy] = cos * px + sin * py, cos * py - sin * px
            if ahead is not None:
                px, py = ahead[..., 0].copy(), ahead[..., 1]
                c, s = cos[..., None], sin[..., None]
                ahead[..., 0], ahead[..., 1] = c * px + s * py, c * py - s * px
        features = offsets[..., self.keep]
        if ahead is None:
            return features
        return np.concatenate([features, ahead.reshape(*ahead.shape[:-2], -1)], axis=-1)

    def torch(self, x: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
        """(N, d) observations (and their (N, H + 1, 3) reference, for a policy with reference steps)
        -> (N, k) features, differentiable, in x's dtype."""
        if x.device not in self._torch:
            self._torch[x.device] = tuple(
                torch.as_tensor(a, device=x.device)
                for a in (self.reference, self.angles, self.keep, self._position)
            )
        target, angles, keep, position = self._torch[x.device]
        offsets = x - target.to(x.dtype)
        ahead = None
        if self.reference_steps:
            points = self._points(torch.as_tensor(reference, dtype=x.dtype, device=x.device), x)
            offsets = offsets.index_copy(1, position, x[:, position] - points[:, 0])
            ahead = points[:, 1:] - x[:, None, position]
        offsets = offsets.index_copy(1, angles, wrap_angle(offsets[:, angles]))
        if self.rotate:
            ix, iy, iyaw = self._xy
            cos, sin = torch.cos(x[:, iyaw]), torch.sin(x[:, iyaw])
            px, py = offsets[:, ix], offsets[:, iy]
            heading = torch.stack([cos * px + sin * py, cos * py - sin * px], dim=1)
            offsets = offsets.index_copy(1, torch.tensor([ix, iy], device=x.device), heading)
            if ahead is not None:
                c, s = cos[:, None], sin[:, None]
                px, py = ahead[..., 0], ahead[..., 1]
                ahead = torch.stack([c * px + s * py, c * py - s * px, ahead[..., 2]], dim=-1)
        features = offsets[:, keep]
        return features if ahead is None else torch.cat([features, ahead.reshape(len(x), -1)], dim=1)


def check_reference_steps(steps: Sequence[int], variables: Sequence[str]) -> tuple[int, ...]:
    """`steps` as a tuple of increasing whole numbers >= 1 (the reference rows a policy reads ahead).
    Raises ConfigError for other values, or for observations without x, y and z."""
    steps = tuple(steps)
    if any(not isinstance(k, int) or isinstance(k, bool) or k < 1 for k in steps) or list(steps) != sorted(
        set(steps)
    ):
        raise ConfigError(
            f"policy reference_steps must be increasing whole numbers >= 1, got {list(steps)!r}"
        )
    if steps and not {"x", "y", "z"} <= set(variables):
        raise ConfigError(
            f"a policy that tracks a reference needs the position (x, y, z) in its observations, got {list(variables)}"
        )
    return steps


class PolicyNetwork(nn.Module):
    """Normalised features (N, k) -> (N, nu) thrust offsets in units of the action scale."""

    def __init__(self, n_features: int, config: PolicyConfig, generator: torch.Generator, actions: int = 4):
        super().__init__()
        self.linear = nn.Linear(n_features, actions, dtype=torch.float64)
        sizes = [n_features, *([config.hidden] * config.layers)]
        self.hidden = nn.ModuleList(
            nn.Linear(a, b, dtype=torch.float64) for a, b in zip(sizes[:-1], sizes[1:])
        )
        self.out = nn.Linear(sizes[-1], actions, dtype=torch.float64) if config.layers else None
        with torch.no_grad():
            for layer in self.hidden:  # torch.nn.Linear's default ranges, drawn from our generator
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.copy_((torch.rand(layer.weight.shape, generator=generator) * 2 - 1) * bound)
                layer.bias.copy_((torch.rand(layer.bias.shape, generator=generator) * 2 - 1) * bound)
            for layer in (self.linear, self.out):
                if layer is not None:
                    layer.weight.zero_()
                    layer.bias.zero_()

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        output = self.linear(features)
        if self.out is None:
            return output
        h = features
        for layer in self.hidden:
            h = torch.tanh(layer(h))
        return output + self.out(h)


class Policy:
    """A policy for one robot and one observation set: features, normalisation and network.

    `actions` is the batched, differentiable torch map (for training); `snapshot` freezes the current
    weights into the numpy map a controller flies.
    """

    def __init__(
        self,
        robot: Robot,
        variables: Sequence[str],
        config: PolicyConfig = PolicyConfig(),
        *,
        target: Sequence[float] | None = None,
        observation: str = "full",
        kind: str = "distill",
        seed: int = 0,
        reference_steps: Sequence[int] = (),
    ):
        """`reference_steps`: the rows of a tracking task's reference the policy reads ahead (none: it
        holds `target`; see PolicyFeatures). Raises ConfigError for an unknown kind, a target that is
        not a 3-vector or reference steps PolicyFeatures refuses."""
        if kind not in POLICY_KINDS:
            raise ConfigError(f"policy kind must be one of {', '.join(POLICY_KINDS)}, got {kind!r}")
        target = tuple(robot.hover_position) if target is None else tuple(map(float, target))
        if len(target) != 3:
            raise ConfigError(f"policy target must be a 3-vector (x, y, z) in metres, got {target!r}")
        self.robot, self.variables, self.config = robot, tuple(variables), config
        self.target, self.observation, self.kind, self.seed = target, observation, kind, int(seed)
        self.features = PolicyFeatures(robot, self.variables, target, config.heading_frame, reference_steps)
        self.reference_steps = self.features.reference_steps
        self.network = PolicyNetwork(
            self.features.size, config, torch.Generator().manual_seed(self.seed), robot.nu
        )
        self.register("feature_mean", torch.zeros(self.features.size, dtype=torch.float64))
        self.register("feature_scale", torch.ones(self.features.size, dtype=torch.float64))
        self.action_scale = float(robot.param("exploration_sigma"))
        self.hover = torch.tensor(robot.hover_thrust, dtype=torch.float64)
        self.low = torch.tensor(robot.ctrl_low, dtype=torch.float64)
        self.high = torch.tensor(robot.ctrl_high, dtype=torch.float64)
        self.training: dict = {}  # how it was trained (seconds, rounds, losses), saved with it

    def register(self, name: str, value: torch.Tensor) -> None:
        """A normalisation buffer, saved and loaded with the network."""
        self.network.register_buffer(name, value)

    def normalise_on(self, states: np.ndarray, references: np.ndarray | None = None) -> None:
        """Scale features to zero mean and unit spread over `states` (N, d), e.g. the training starts
        (with their (N, H + 1, 3) `references` for a policy that tracks one)."""
        features = self.features.numpy(np.asarray(states, dtype=np.float64), references)
        std = features.std(0)
        self.network.feature_mean.copy_(torch.from_numpy(features.mean(0)))
        self.network.feature_scale.copy_(torch.from_numpy(np.where(std > _SCALE_FLOOR, std, 1.0)))

    def raw_actions(self, x: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
        """(N, d) observations (and their (N, H + 1, 3) reference, for a policy that tracks one) ->
        (N, nu) thrusts before clipping to the actuator range."""
        net = self.network
        features = self.features.torch(x.to(torch.float64), reference)
        return self.hover + self.action_scale * net((features - net.feature_mean) / net.feature_scale)

    def actions(self, x: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
        """(N, d) observations -> (N, nu) thrusts inside the actuator range (differentiable)."""
        return torch.maximum(torch.minimum(self.raw_actions(x, reference), self.high), self.low)

    def parameters(self) -> list[nn.Parameter]:
        return list(self.network.parameters())

    def snapshot(self) -> NumpyPolicy:
        """The current weights as the numpy map `act` flies (later training does not change it).

        The normalisation and the action scale are folded into the weights, and the linear part rides
        with the first hidden layer in one matrix, so a decision is a handful of numpy calls.
        """
        net = self.network
        weight = lambda layer: layer.weight.detach().numpy().T  # noqa: E731  (in, out)
        bias = lambda layer: layer.bias.detach().numpy()  # noqa: E731
        inverse = 1.0 / net.feature_scale.numpy()
        mean = net.feature_mean.numpy()
        scale = self.action_scale
        first_w = [scale * weight(net.linear)] + ([weight(net.hidden[0])] if net.hidden else [])
        first_b = [self.hover.numpy() + scale * bias(net.linear)] + (
            [bias(net.hidden[0])] if net.hidden else []
        )
        if net.out is not None:
            first_b[0] = first_b[0] + scale * bias(net.out)
        w = inverse[:, None] * np.concatenate(first_w, axis=1)  # (k, nu + h): normalisation folded in
        b = np.concatenate(first_b) - mean @ w
        return NumpyPolicy(
            features=self.features,
            first=(w.copy(), b.copy()),
            hidden=tuple((weight(layer).copy(), bias(layer).copy()) for layer in net.hidden[1:]),
            out=None if net.out is None else scale * weight(net.out),
            low=self.low.numpy(),
            high=self.high.numpy(),
        )

    def describe(self) -> dict:
        """What the policy file records about it besides tensors."""
        return {
            "kind": self.kind,
            "config": dataclasses.asdict(self.config),
            "robot": self.robot.name,
            "variables": list(self.variables),
            "observation": self.observation,
            "target": list(self.target),
            "features": list(self.features.names),
            "reference_steps": list(self.reference_steps),
            "seed": self.seed,
            "training": self.training,
        }


@dataclass(frozen=True, eq=False)
class NumpyPolicy:
    """The policy's map on one observation, in float64 numpy: what a flight evaluates each step."""

    features: PolicyFeatures
    first: tuple[np.ndarray, np.ndarray]  # (k, nu + h) and (nu + h,): thrusts of the linear part | layer 1
    hidden: tuple[tuple[np.ndarray, np.ndarray], ...]  # later hidden layers: (in, out) weights, biases
    out: np.ndarray | None  # (h, nu) output layer, in newtons (None: the linear part alone)
    low: np.ndarray  # (nu,) actuator lower limits
    high: np.ndarray  # (nu,) actuator upper limits

    def __call__(self, x: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """(d,) observation (and its (H + 1, 3) reference, for a policy that tracks one) -> (nu,) thrusts."""
        z = self.features.one(x, reference) @ self.first[0] + self.first[1]
        nu = self.low.size
        u = z[:nu]
        if self.out is not None:
            h = np.tanh(z[nu:])
            for weight, bias in self.hidden:
                h = np.tanh(h @ weight + bias)
            u = u + h @ self.out
        return np.minimum(np.maximum(u, self.low), self.high)


class PolicyController:
    """Flies a policy: `act` reads the observation under `observation_key` (and a tracking policy the
    task's `reference`) and evaluates the network. A tracking policy on a task without a reference, or
    a hover policy on a task with one, is refused (ConfigError) at its first step: it would fly another
    target than the task's."""

    def __init__(self, policy: Policy, observation_key: str | None = None):
        """`observation_key`: what the policy reads; None: the episode loop's "measured" (the sensors it
        was trained on), or "state" in an observation without it."""
        self.policy = policy
        self.key = observation_key
        self._map = policy.snapshot()
        self._size = len(policy.variables)

    def reset(self) -> None:
        pass  # a policy has no memory between steps

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        key = self.key or observation_key(observation, "measured")
        x = observation[key]
        if len(x) != self._size:
            raise ConfigError(
                f"observation {key!r} has shape {np.shape(x)}, expected ({self._size},) for the "
                f"policy's variables {list(self.policy.variables)}"
            )
        reference = observation.get(REFERENCE)
        check_policy_task(self.policy, reference is not None)
        return self._map(x, reference)


def check_policy_task(policy: Policy, tracking: bool) -> None:
    """Raises ConfigError unless `policy` tracks a reference exactly when the task has one (`tracking`)."""
    if bool(policy.reference_steps) == tracking:
        return
    if tracking:
        raise ConfigError(
            "this policy holds the hover target (trained without a reference); the task has a reference "
            "to track: train one on the task (mjlearn run --task track --controller distill) or fly hover"
        )
    raise ConfigError(
        f"this policy tracks a reference (trained on a tracking task, reading it {list(policy.reference_steps)} "
        "steps ahead); the task has none: fly it on --task track"
    )
