"""The policy file (`policy.pt`): one `torch.save` of tensors and a JSON string, read back weights-only.

Like a model file, it unpickles nothing but tensors and plain containers. Its metadata names the robot,
the MJCF it was trained for (file name and SHA-256 of the file's bytes), the observation variables and
sensor set, the target, the reference steps it reads ahead on a tracking task (`reference_steps`;
none, or absent in files written before it, for a policy that holds the target), the network config
and how it was trained. `load_policy` refuses a file for
another robot, another MJCF (the same name, edited since) or another observation set, and checks
everything a model file's loading checks before it builds anything: the metadata's keys and types,
tensors of float32/float64 only and finite, the network size the metadata describes against the
tensors stored (on torch's meta device, so an absurd size allocates nothing), and the robot's name:
what the policy is checked against, never a path to load.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import torch

import mjlearn
from mjlearn.controllers.policy import Policy, PolicyConfig, PolicyFeatures, PolicyNetwork
from mjlearn.core.fileio import (
    atomic_write,
    check_described_size,
    check_metadata,
    missing_input,
    read_tagged_torch_file,
)
from mjlearn.errors import MjlearnError, PolicyFileError
from mjlearn.robots import Robot, available_robots, load_robot
from mjlearn.sim.sensors import ObservationModel

FORMAT = "mjlearn.policy"
VERSION = 1
# What a policy file's metadata must hold, and of which type (training: optional).
_META_KINDS = {
    "kind": str,
    "config": dict,
    "robot": str,
    "variables": list,
    "observation": str,
    "target": list,
    "seed": int,
    "mjcf": dict,
}


def mjcf_identity(robot: Robot) -> dict:
    """The robot's name, MJCF file name and the SHA-256 of its bytes: what a policy is bound to."""
    digest = hashlib.sha256(Path(robot.xml_path).read_bytes()).hexdigest()
    return {"robot": robot.name, "file": Path(robot.xml_path).name, "sha256": digest}


def save_policy(policy: Policy, path: str | os.PathLike[str]) -> Path:
    """Write the policy atomically to one file; returns the path."""
    meta = {
        "format": FORMAT,
        "version": VERSION,
        **policy.describe(),
        "mjcf": mjcf_identity(policy.robot),
        "mjlearn_version": mjlearn.__version__,
    }
    tensors = {k: v.detach().cpu().clone() for k, v in policy.network.state_dict().items()}
    path = Path(path)
    with atomic_write(path) as handle:
        torch.save({"metadata": json.dumps(meta), "tensors": tensors}, handle)
    return path


def read_policy_file(path: str | os.PathLike[str]) -> tuple[dict, dict[str, torch.Tensor]]:
    """(metadata, tensors) of a policy file: its format and version, its metadata's keys and types,
    and its tensors (float32/float64, finite: `read_tagged_torch_file`), checked.

    Raises PolicyFileError for a missing, corrupt, hostile or foreign file, or another format version.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(
            f"policy file {str(path)!r} {missing_input(path)}: expected a policy.pt made by mjlearn run "
            f"--controller distill or bptt"
        )
    meta, tensors = read_tagged_torch_file(path, PolicyFileError, "policy", FORMAT, VERSION)
    check_metadata(path, meta, _META_KINDS, PolicyFileError, "policy")
    if not all(isinstance(meta["mjcf"].get(key), str) for key in ("file", "sha256")):
        raise PolicyFileError(f"{path.name}: policy metadata 'mjcf' must name the MJCF's file and sha256")
    target = meta["target"]
    if len(target) != 3 or not all(_finite_number(v) for v in target):
        raise PolicyFileError(
            f"{path.name}: policy metadata 'target' must be 3 finite numbers, got {target!r}"
        )
    steps = meta.get("reference_steps", [])
    if not isinstance(steps, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in steps):
        raise PolicyFileError(
            f"{path.name}: policy metadata 'reference_steps' must be whole numbers, got {steps!r}"
        )
    if not isinstance(meta.get("training", {}), dict):
        raise PolicyFileError(f"{path.name}: policy metadata 'training' must be an object")
    return meta, tensors


def policy_robot(path: str | os.PathLike[str]) -> str:
    """The name of the robot a policy file was trained for, one mjlearn ships (what `load_robot` loads
    by name). Raises PolicyFileError as `read_policy_file` does, and for a robot mjlearn does not ship."""
    return _shipped_robot(Path(path), read_policy_file(path)[0])


def _shipped_robot(path: Path, meta: dict) -> str:
    if meta["robot"] not in available_robots():
        raise PolicyFileError(
            f"{path.name} was trained for robot {meta['robot']!r}, which is not one mjlearn ships: "
            "give the MJCF it was trained on (rollout --robot FILE.xml)"
        )
    return meta["robot"]


def load_policy(
    path: str | os.PathLike[str],
    robot: Robot | str | None = None,
    variables: Sequence[str] | None = None,
) -> Policy:
    """A saved policy, for `robot` (default: the robot it names, loaded by name) and the given
    observation variables.

    Everything is checked before the network is built: the file (`read_policy_file`), the robot and
    its MJCF's SHA-256, the network config, and the size it describes against the tensors stored.
    Raises PolicyFileError for a missing, corrupt, hostile or foreign file, another version, and a
    robot, MJCF or observation set other than the ones asked for.
    """
    path = Path(path)
    meta, tensors = read_policy_file(path)
    try:
        robot = _robot_for(path, meta, robot)
        if variables is not None and tuple(meta["variables"]) != tuple(variables):
            raise PolicyFileError(
                f"{path.name} was trained on observations {meta['variables']}, not {list(variables)}"
            )
        if ObservationModel(meta["observation"]).variables != tuple(meta["variables"]):
            raise PolicyFileError(
                f"{path.name}: its observation set {meta['observation']!r} does not give the variables "
                f"it names {meta['variables']}"
            )
        config = PolicyConfig(**meta["config"])
        steps = meta.get("reference_steps", [])
        features = PolicyFeatures(robot, meta["variables"], meta["target"], config.heading_frame, steps)
        check_described_size(
            path,
            PolicyFileError,
            "policy network",
            lambda: PolicyNetwork(features.size, config, torch.Generator()),
            tensors,
        )
        stored = tuple(getattr(tensors.get("feature_mean"), "shape", ()))
        if stored != (features.size,):
            raise PolicyFileError(
                f"{path.name}: its metadata describes {features.size} input features (variables and "
                f"reference_steps {steps}), but the stored network's feature_mean has shape {stored}: corrupt or edited"
            )
        policy = Policy(
            robot,
            meta["variables"],
            config,
            target=meta["target"],
            observation=meta["observation"],
            kind=meta["kind"],
            seed=meta["seed"],
            reference_steps=steps,
        )
        policy.network.load_state_dict(tensors, strict=True)
    except PolicyFileError:
        raise
    except (KeyError, RuntimeError, TypeError, ValueError, MjlearnError) as error:
        raise PolicyFileError(f"{path.name}: stored policy does not fit its description ({error})") from None
    policy.training = meta.get("training", {})
    return policy


def _robot_for(path: Path, meta: dict, robot: Robot | str | None) -> Robot:
    """The robot to fly the policy on: `robot` (a Robot, a name or an MJCF path the caller gives), else
    the robot the file names, by name only; refused unless it is the robot and MJCF trained for."""
    if not isinstance(robot, Robot):
        robot = load_robot(_shipped_robot(path, meta) if robot is None else robot)
    if meta["robot"] != robot.name:
        raise PolicyFileError(f"{path.name} was trained for robot {meta['robot']!r}, not {robot.name!r}")
    if meta["mjcf"]["sha256"] != mjcf_identity(robot)["sha256"]:
        raise PolicyFileError(
            f"{path.name} was trained for another version of {meta['mjcf']['file']} (SHA-256 "
            f"{meta['mjcf']['sha256'][:12]}..., the file now is {mjcf_identity(robot)['sha256'][:12]}...): "
            f"retrain the policy for the robot as it is now"
        )
    return robot


def _finite_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
