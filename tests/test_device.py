"""Device selection: auto falls back to the CPU; CUDA without a GPU is a clear error."""

from __future__ import annotations

import pytest
import torch

from mjlearn.core.device import resolve_device
from mjlearn.errors import DeviceError, UnknownNameError


def test_auto_takes_cuda_only_when_torch_sees_it():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto").type == expected


def test_cpu_is_always_available():
    assert resolve_device("cpu") == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
def test_cuda_without_a_gpu_says_so():
    with pytest.raises(DeviceError, match="torch sees no CUDA GPU"):
        resolve_device("cuda")


def test_unknown_device_lists_the_choices():
    with pytest.raises(UnknownNameError, match="expected one of auto, cpu, cuda"):
        resolve_device("tpu")
