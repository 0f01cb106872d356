"""`--controller sb3`: a stable-baselines3 policy (its `.zip`) flying through the controller interface.

The policy must have been trained on a normalised 12-state interface: `mjlearn/LearnedModelNorm-v0`
(the learned-model env) or a `mjlearn/<Robot><Task>Norm-v0` id made with `observation_keys=("state",)`.
In a flight it reads the loop's `estimate` (the 12-state as the robot's sensors give it, never the true
state), clipped into its observation space and cast to float32 as those ids observe (`rl_observation`),
and its deterministic action in [-1, 1] becomes thrusts by the Norm ids' own mapping (`ThrustScale`).

Nothing in the zip is unpickled, so stable-baselines3 need not be installed to fly one: its `data`
entry is read as JSON (the policy class's module, the spaces, the readable `policy_kwargs`) and its
`policy.pth` by `torch.load(weights_only=True)` (tensors only). The deterministic actor is rebuilt from
the state dict's keys and shapes and the activation that `policy_kwargs` names (stable-baselines3's
default where it names none): SAC's `actor.latent_pi` + `actor.mu`, squashed by tanh and unscaled as
SAC's `predict` does; PPO's and A2C's `mlp_extractor.policy_net` + `action_net`, clipped to the action
space as their `predict` does. Anything else (gSDE, squashed PPO, other feature extractors, TD3's
actor, CNN or dict policies) is refused with the reason.
"""

from __future__ import annotations

import json
import os
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjlearn.core.fileio import missing_input
from mjlearn.errors import PolicyFileError
from mjlearn.gym.spaces import ThrustScale, observation_bounds, rl_observation
from mjlearn.robots import Robot
from mjlearn.sim.loop import observation_key

STATE_SIZE = 12
# stable-baselines3's activations by the readable name its `data` JSON gives them, and each policy
# family's default (SAC: ReLU, ActorCriticPolicy: Tanh)
ACTIVATIONS = {name: getattr(torch.nn, name) for name in ("ReLU", "Tanh", "ELU", "GELU", "SiLU", "LeakyReLU")}
# (policy module, actor's hidden layers, actor's output layer, squashed, default activation)
LAYOUTS = {
    "stable_baselines3.sac.policies": ("actor.latent_pi", "actor.mu", True, "ReLU"),
    "stable_baselines3.common.policies": ("mlp_extractor.policy_net", "action_net", False, "Tanh"),
}
# policy_kwargs that leave the deterministic actor as rebuilt here (with the values allowed, None: any)
HARMLESS = {
    "activation_fn": None,
    "net_arch": None,
    "log_std_init": None,
    "ortho_init": None,
    "use_expln": None,
    "clip_mean": None,
    "n_critics": None,
    "share_features_extractor": None,
    "optimizer_kwargs": None,
    "optimizer_class": None,
    "normalize_images": None,
    "use_sde": (False,),
    "squash_output": (False,),
    "full_std": None,
}


def _shape(value) -> list:
    """A space's shape as the zip's JSON holds it: a list, or its text (older versions)."""
    return list(json.loads(value) if isinstance(value, str) else value)


def _bound(text) -> np.ndarray:
    """A Box bound from the JSON's numpy text ('[-2. -2. 0. -inf ...]'), float64."""
    if not isinstance(text, str) or "..." in text:
        raise ValueError(f"unreadable bound {text!r}")
    return np.array([float(v) for v in text.replace("[", " ").replace("]", " ").split()])


@dataclass(frozen=True, eq=False)
class SpaceBox:
    """A float32 Box space as the zip's JSON describes it: its bounds, read as float64."""

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        if self.low.shape != self.high.shape or self.low.ndim != 1:
            raise ValueError(f"space bounds of shapes {self.low.shape} and {self.high.shape}")

    @classmethod
    def from_json(cls, entry: Mapping) -> SpaceBox:
        """Raises ValueError (or KeyError) for an entry that is not a 1-D float32 Box."""
        if "Box" not in str(entry[":type:"]) or entry.get("dtype") != "float32":
            raise ValueError(f"a {entry[':type:']} of {entry.get('dtype')}, not a float32 Box")
        box = cls(_bound(entry["low"]), _bound(entry["high"]))
        if list(box.low.shape) != _shape(entry["_shape"]):
            raise ValueError(f"bounds of {box.low.size} values for a space of shape {entry['_shape']}")
        return box


def _zip_entries(path: Path) -> tuple[dict, dict]:
    """The zip's `data` JSON and `policy.pth` state dict (tensors only). Raises PolicyFileError."""
    if not path.is_file():
        raise PolicyFileError(
            f"sb3 policy {str(path)!r} {missing_input(path)}: expected a stable-baselines3 .zip"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
            with archive.open("policy.pth") as stream:
                state = torch.load(stream, map_location="cpu", weights_only=True)
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, RuntimeError, pickle.UnpicklingError) as error:
        raise PolicyFileError(f"{path.name} is not a stable-baselines3 policy file ({error})") from None
    if not isinstance(data, dict) or not isinstance(state, dict):
        raise PolicyFileError(f"{path.name} is not a stable-baselines3 policy file (no data or state dict)")
    return data, state


def _policy_kwargs(name: str, data: dict, default: str) -> type[torch.nn.Module]:
    """The activation of the policy's readable `policy_kwargs`; refuses settings that change the actor."""
    kwargs = {k: v for k, v in (data.get("policy_kwargs") or {}).items() if not k.startswith(":")}
    kwargs.setdefault("use_sde", data.get("use_sde", False))  # on-policy algorithms keep it outside
    for key, value in kwargs.items():
        if key not in HARMLESS or (HARMLESS[key] is not None and value not in HARMLESS[key]):
            raise PolicyFileError(f"{name}: policy_kwargs {key}={value!r} makes an actor not rebuilt here")
    activation = str(kwargs.get("activation_fn", default)).rsplit(".", 1)[-1].strip("'>")
    if activation not in ACTIVATIONS:
        raise PolicyFileError(
            f"{name}: activation {kwargs['activation_fn']!r} is not one of {sorted(ACTIVATIONS)}"
        )
    return ACTIVATIONS[activation]


def _linear(state: dict, prefix: str) -> torch.nn.Linear:
    """The Linear layer of `prefix`.weight / `prefix`.bias in `state`, float32."""
    weight, bias = state[f"{prefix}.weight"], state[f"{prefix}.bias"]
    if weight.ndim != 2 or bias.shape != weight.shape[:1]:
        raise ValueError(f"{prefix}: weight {tuple(weight.shape)} and bias {tuple(bias.shape)}")
    layer = torch.nn.Linear(weight.shape[1], weight.shape[0])
    layer.load_state_dict({"weight": weight.float(), "bias": bias.float()})
    return layer


def _actor(name: str, state: dict, hidden: str, output: str, activation) -> torch.nn.Sequential:
    """Hidden Linear layers (`hidden`.0, .2, ... each followed by `activation`) and the output layer."""
    indices = sorted({int(k[len(hidden) + 1 :].split(".")[0]) for k in state if k.startswith(hidden + ".")})
    if indices != list(range(0, 2 * len(indices), 2)) or f"{output}.weight" not in state:
        raise PolicyFileError(f"{name}: its state dict holds no {hidden} / {output} actor of Linear layers")
    try:
        layers = [m for i in indices for m in (_linear(state, f"{hidden}.{i}"), activation())]
        network = torch.nn.Sequential(*layers, _linear(state, output)).eval()
        network(torch.zeros(1, network[0].in_features))  # the layers chain
    except (ValueError, RuntimeError) as error:
        raise PolicyFileError(f"{name}: its actor's layers do not chain ({error})") from None
    return network.requires_grad_(False)


@dataclass(frozen=True, eq=False)
class SB3Policy:
    """The deterministic actor of a stable-baselines3 zip, as its `predict(deterministic=True)` acts."""

    network: torch.nn.Sequential
    squashed: bool  # SAC: tanh, then unscaled to the action space; else clipped to it
    observation: SpaceBox
    action: SpaceBox

    def __post_init__(self) -> None:
        if self.network[0].in_features != self.observation.low.size:
            raise PolicyFileError(
                f"an actor of {self.network[0].in_features} inputs for {self.observation.low.size}"
            )
        if self.network[-1].out_features != self.action.low.size:
            raise PolicyFileError(
                f"an actor of {self.network[-1].out_features} outputs for {self.action.low.size}"
            )

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The (nu,) float32 action of one float32 observation."""
        with torch.no_grad():
            out = self.network(torch.as_tensor(observation, dtype=torch.float32).reshape(1, -1))
        low, high = (bound.astype(np.float32) for bound in (self.action.low, self.action.high))
        if self.squashed:  # stable-baselines3's unscale_action, in its float32
            return (low + 0.5 * (torch.tanh(out).numpy()[0] + 1.0) * (high - low)).astype(np.float32)
        return np.clip(out.numpy()[0], low, high)


def read_policy(path: str | os.PathLike[str]) -> SB3Policy:
    """The deterministic actor in a stable-baselines3 zip, read without unpickling.

    Raises PolicyFileError for a missing file, one that is not a stable-baselines3 zip, or one whose
    actor is not SAC's or PPO's/A2C's MLP (see the module docstring).
    """
    path = Path(path)
    data, state = _zip_entries(path)
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    if module not in LAYOUTS:
        raise PolicyFileError(
            f"{path.name}: a {module or 'unnamed'} policy; the sb3 controller rebuilds SAC's and PPO's/A2C's"
        )
    hidden, output, squashed, default = LAYOUTS[module]
    activation = _policy_kwargs(path.name, data, default)
    try:
        spaces = [SpaceBox.from_json(data[key]) for key in ("observation_space", "action_space")]
    except (KeyError, TypeError, ValueError) as error:
        raise PolicyFileError(f"{path.name}: its spaces are not 1-D float32 Boxes ({error})") from None
    return SB3Policy(_actor(path.name, state, hidden, output, activation), squashed, *spaces)


def load_sb3(path: str | os.PathLike[str], robot: Robot, target: np.ndarray | None = None) -> SB3Policy:
    """The policy in `path`, checked against `robot`'s normalised interface.

    Raises PolicyFileError for what `read_policy` refuses, and for a policy trained on other spaces
    than `robot`'s (`target`: the flight's, default the robot's hover point) normalised 12-state one.
    """
    path = Path(path)
    policy = read_policy(path)
    shapes = [policy.observation.low.size, policy.action.low.size]
    if shapes != [STATE_SIZE, robot.nu]:
        raise PolicyFileError(
            f"{path.name} observes [{shapes[0]}] and acts [{shapes[1]}]: an sb3 controller flies policies of "
            f"the 12-state and {robot.nu} normalised thrusts (mjlearn/LearnedModelNorm-v0, or a Norm id with "
            f'observation_keys=("state",))'
        )
    _check_spaces(path, policy, robot, target)
    return policy


def _check_spaces(path: Path, policy: SB3Policy, robot: Robot, target: np.ndarray | None) -> None:
    """Refuse a policy whose action space is not [-1, 1]^nu or whose observation bounds are not the
    normalised ids' for `robot` at `target` (another robot's flight box or hover height)."""
    if not (np.all(policy.action.low == -1.0) and np.all(policy.action.high == 1.0)):
        raise PolicyFileError(f"{path.name}: its actions are not the normalised interface's [-1, 1]")
    target = robot.hover_position if target is None else np.asarray(target)
    low, high = observation_bounds(("state",), {"state": STATE_SIZE}, robot, target)
    if not (
        np.allclose(policy.observation.low, low.astype(np.float32))
        and np.allclose(policy.observation.high, high.astype(np.float32))
    ):
        raise PolicyFileError(
            f"{path.name} was trained on observation bounds {policy.observation.low.tolist()} .. "
            f"{policy.observation.high.tolist()}, not {robot.name}'s flight box around {target.tolist()}: "
            f"train it for this robot and target"
        )


class SB3Controller:
    """Flies a stable-baselines3 policy on the sensors' 12-state (see the module docstring)."""

    def __init__(self, policy: SB3Policy, robot: Robot):
        self.policy = policy
        self.scale = ThrustScale.for_robot(robot)
        self._bounds = (policy.observation.low, policy.observation.high)

    def reset(self) -> None:
        pass  # the policies flown here are feed-forward

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        x = rl_observation(observation[observation_key(observation, "estimate")], self._bounds)
        return self.scale.thrust(np.asarray(self.policy.act(x), np.float64).reshape(self.scale.hover.size))


__all__ = ["SB3Controller", "SB3Policy", "load_sb3", "read_policy"]
