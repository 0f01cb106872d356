"""The policy file (`policy.pt`): one `torch.save` of tensors and a JSON string, read back weights-only.

Like a model file, it unpickles nothing but tensors and plain containers. Its metadata names the robot,
the MJCF it was trained for (file name and SHA-256 of the file's bytes), the observation variables and
sensor set, the target, the network config and how it was trained. `load_policy` refuses a file for
another robot, another MJCF (the same name, edited since) or another observation set.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path

import torch

import mjlearn
from mjlearn.controllers.policy import Policy, PolicyConfig
from mjlearn.errors import MjlearnError, PolicyFileError
from mjlearn.fileio import atomic_write, missing_input, read_tagged_torch_file
from mjlearn.robots import Robot, load_robot

FORMAT = "mjlearn.policy"
VERSION = 1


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
    """(metadata, tensors) of a policy file, checked for format and version only.

    Raises PolicyFileError for a missing, corrupt or foreign file, or another format version.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(
            f"policy file {str(path)!r} {missing_input(path)}: expected a policy.pt made by mjlearn run "
            f"--controller distill or bptt"
        )
    return read_tagged_torch_file(path, PolicyFileError, "policy", FORMAT, VERSION)


def load_policy(
    path: str | os.PathLike[str],
    robot: Robot | str | None = None,
    variables: Sequence[str] | None = None,
) -> Policy:
    """A saved policy, for `robot` (default: the robot it names) and the given observation variables.

    Raises PolicyFileError for a missing, corrupt or foreign file, another version, and a robot,
    MJCF or observation set other than the ones asked for.
    """
    path = Path(path)
    meta, tensors = read_policy_file(path)
    try:
        robot = (
            load_robot(meta["robot"] if robot is None else robot) if not isinstance(robot, Robot) else robot
        )
        if meta["robot"] != robot.name:
            raise PolicyFileError(f"{path.name} was trained for robot {meta['robot']!r}, not {robot.name!r}")
        if meta["mjcf"]["sha256"] != mjcf_identity(robot)["sha256"]:
            raise PolicyFileError(
                f"{path.name} was trained for another version of {meta['mjcf']['file']} (SHA-256 "
                f"{meta['mjcf']['sha256'][:12]}..., the file now is {mjcf_identity(robot)['sha256'][:12]}...): "
                f"retrain the policy for the robot as it is now"
            )
        if variables is not None and tuple(meta["variables"]) != tuple(variables):
            raise PolicyFileError(
                f"{path.name} was trained on observations {meta['variables']}, not {list(variables)}"
            )
        policy = Policy(
            robot,
            meta["variables"],
            PolicyConfig(**meta["config"]),
            target=meta["target"],
            observation=meta["observation"],
            kind=meta["kind"],
            seed=meta["seed"],
        )
        policy.network.load_state_dict(tensors, strict=True)
    except PolicyFileError:
        raise
    except (KeyError, RuntimeError, TypeError, ValueError, MjlearnError) as error:
        raise PolicyFileError(f"{path.name}: stored policy does not fit its description ({error})") from None
    policy.training = meta.get("training", {})
    return policy
