"""The machine the figures come from."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import mujoco
import torch

import mjlearn


def machine(quick: bool = False) -> dict:
    """Cores, CPU model, library versions, the GL backend and how busy the machine was."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cores": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "mujoco": mujoco.__version__,
        "mjlearn": mjlearn.__version__,
        "gl_backend": os.environ.get("MUJOCO_GL"),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "load_1min": os.getloadavg()[0],  # other work on the machine: wall times grow with it
    }
