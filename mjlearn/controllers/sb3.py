"""`--controller sb3`: a stable-baselines3 policy (its `.zip`) flying through the controller interface.

The policy must have been trained on a normalised 12-state interface: `mjlearn/LearnedModelNorm-v0`
(the learned-model env) or a `mjlearn/<Robot><Task>Norm-v0` id made with `observation_keys=("state",)`.
In a flight it reads the loop's `estimate` (the 12-state as the robot's sensors give it, never the true
state), clipped into its observation space and cast to float32 as those ids observe (`rl_observation`),
and its deterministic action in [-1, 1] becomes thrusts by the Norm ids' own mapping (`ThrustScale`).

The zip's `data` entry is read as JSON first (the algorithm, the spaces), so that a file for another
interface is refused before stable-baselines3 loads it; loading then unpickles the policy's classes
(stable-baselines3's format): fly only zips you trust, as with any pickle.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mjlearn.core.fileio import missing_input
from mjlearn.errors import EnvironmentIOError, PolicyFileError
from mjlearn.gym.spaces import ThrustScale, observation_bounds, rl_observation
from mjlearn.robots import Robot
from mjlearn.sim.loop import observation_key

STATE_SIZE = 12
INSTALL = 'pip install "mjlearn[rl]" (or pip install stable-baselines3)'


def _shape(value) -> list:
    """A space's shape as the zip's JSON holds it: a list, or its text (older versions)."""
    return list(json.loads(value) if isinstance(value, str) else value)


def _zip_data(path: Path) -> dict:
    """The zip's `data` entry, JSON (nothing unpickled). Raises PolicyFileError."""
    if not path.is_file():
        raise PolicyFileError(
            f"sb3 policy {str(path)!r} {missing_input(path)}: expected a stable-baselines3 .zip"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
        shapes = [_shape(data[key]["_shape"]) for key in ("observation_space", "action_space")]
    except (zipfile.BadZipFile, KeyError, TypeError, ValueError, OSError) as error:
        raise PolicyFileError(f"{path.name} is not a stable-baselines3 policy file ({error})") from None
    if shapes != [[STATE_SIZE], [4]]:
        raise PolicyFileError(
            f"{path.name} observes {shapes[0]} and acts {shapes[1]}: an sb3 controller flies policies of the "
            f"12-state and 4 normalised thrusts (mjlearn/LearnedModelNorm-v0, or a Norm id with "
            f'observation_keys=("state",))'
        )
    return {"algorithm": str(module).split(".")[1].upper() if str(module).count(".") >= 2 else ""}


def load_sb3(path: str | os.PathLike[str], robot: Robot, target: np.ndarray | None = None):
    """The stable-baselines3 model in `path`, checked against `robot`'s normalised interface.

    Raises EnvironmentIOError without stable-baselines3; PolicyFileError for a missing file, one that is
    not a stable-baselines3 zip, or one trained on other spaces than `robot`'s (`target`: the flight's,
    default the robot's hover point) normalised 12-state interface.
    """
    path = Path(path)
    algorithm = _zip_data(path)["algorithm"]
    try:
        import stable_baselines3
    except ImportError:
        raise EnvironmentIOError(f"--controller sb3 needs stable-baselines3: {INSTALL}") from None
    cls = getattr(stable_baselines3, algorithm, None)
    if cls is None:
        raise PolicyFileError(f"{path.name}: no stable-baselines3 algorithm {algorithm!r} made it")
    try:
        agent = cls.load(path, device="cpu")
    except (OSError, ValueError, KeyError, RuntimeError, AttributeError, TypeError) as error:
        raise PolicyFileError(f"{path.name}: stable-baselines3 cannot load it ({error})") from None
    _check_spaces(path, agent, robot, target)
    return agent


def _check_spaces(path: Path, agent, robot: Robot, target: np.ndarray | None) -> None:
    """Refuse a policy whose action space is not [-1, 1]^4 or whose observation bounds are not the
    normalised ids' for `robot` at `target` (another robot's flight box or hover height)."""
    action, observation = agent.action_space, agent.observation_space
    if not (np.all(action.low == -1.0) and np.all(action.high == 1.0)):
        raise PolicyFileError(f"{path.name}: its actions are not the normalised interface's [-1, 1]")
    target = robot.hover_position if target is None else np.asarray(target)
    low, high = observation_bounds(("state",), {"state": STATE_SIZE}, robot, target)
    if not (
        np.allclose(observation.low, low.astype(np.float32))
        and np.allclose(observation.high, high.astype(np.float32))
    ):
        raise PolicyFileError(
            f"{path.name} was trained on observation bounds {observation.low.tolist()} .. {observation.high.tolist()}, "
            f"not {robot.name}'s flight box around {target.tolist()}: train it for this robot and target"
        )


class SB3Controller:
    """Flies a stable-baselines3 policy on the sensors' 12-state (see the module docstring)."""

    def __init__(self, agent, robot: Robot):
        self.agent = agent
        self.scale = ThrustScale.for_robot(robot)
        space = agent.observation_space
        self._bounds = (np.asarray(space.low, np.float64), np.asarray(space.high, np.float64))

    def reset(self) -> None:
        pass  # the policies flown here are feed-forward

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        x = rl_observation(observation[observation_key(observation, "estimate")], self._bounds)
        action, _ = self.agent.predict(x, deterministic=True)
        return self.scale.thrust(np.asarray(action, np.float64).reshape(self.scale.hover.size))


__all__ = ["SB3Controller", "load_sb3"]
