"""Compute device selection for models and MPC (MuJoCo physics always runs on the CPU)."""

from __future__ import annotations

import torch

from mjlearn.errors import DeviceError, UnknownNameError

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str = "cpu") -> torch.device:
    """`auto` takes CUDA when torch sees it, else CPU; `cuda` without a GPU is a clear error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise DeviceError(
                f"device {name!r} asked for, but torch sees no CUDA GPU (torch {torch.__version__}); "
                "use --device cpu or auto, or install a CUDA build of torch"
            )
        return torch.device(name)
    raise UnknownNameError("device", name, DEVICES)
