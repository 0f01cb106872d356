"""Learned dynamics models behind one interface (base.DynamicsModel), by registry name.

lstsq: eqs. (13)-(14); mlp: eqs. (15)-(16); ensemble: PETS; structured: eq. (12); gp: exact GP;
physics: the MJCF in MuJoCo, step by step (the sim-to-real reference); residual: physics + a learned
correction.
Add a model by adding a module with a `@register_model` class and importing it here.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from mjlearn.core.budgets import check_memory
from mjlearn.models import ensemble, gp, lstsq, mlp, physics, residual, structured  # noqa: F401  (registers)
from mjlearn.models.base import MODELS, DynamicsModel, config_from_dict, model_class, register_model


def available_models() -> tuple[str, ...]:
    """Registered model names."""
    return tuple(sorted(MODELS))


def make_model(
    name: str,
    robot: str,
    variables: Sequence[str],
    seed: int = 0,
    device: str = "cpu",
    channels: Sequence[str] = (),
    options: Mapping[str, object] | None = None,
    **overrides,
) -> DynamicsModel:
    """An unfitted model `name` for `robot` and observation `variables`; `overrides` set config fields,
    as do `options` (for fields named like an argument here: the physics model's `robot` file).

    `channels`: data channels (an imported log's `dt`, `vbat`) the model takes as inputs beside u.
    Raises ConfigError for an invalid option, or a model whose fit would not fit in memory.
    """
    cls = model_class(name)
    config = config_from_dict(cls, {**(options or {}), **overrides})
    check_memory(config.memory_needs(len(variables), len(channels)))
    return cls(robot, variables, config, seed=seed, device=device, channels=channels)


def load_model(
    path: str | os.PathLike[str],
    robot: str | None = None,
    variables: Sequence[str] | None = None,
    device: str = "cpu",
) -> DynamicsModel:
    """A saved model; refuses files for another robot or observation set (ModelFileError)."""
    return DynamicsModel.load(path, robot=robot, variables=variables, device=device)


__all__ = ["DynamicsModel", "MODELS", "available_models", "load_model", "make_model", "register_model"]
