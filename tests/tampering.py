"""Saved model and policy files with their metadata changed, as a hostile or careless hand would."""

from __future__ import annotations

import json
from pathlib import Path

import torch


def tampered(source: Path, target: Path, change) -> Path:
    """`source` (a model.pt or policy.pt) saved to `target` after `change(meta, tensors)` edited it."""
    payload = torch.load(source, weights_only=True)
    meta = json.loads(payload["metadata"])
    change(meta, payload["tensors"])
    payload["metadata"] = json.dumps(meta)
    torch.save(payload, target)
    return target


def set_key(key, value):
    """A `change` that sets one metadata key."""
    return lambda meta, tensors: meta.__setitem__(key, value)
