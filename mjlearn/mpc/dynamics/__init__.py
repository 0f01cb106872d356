"""Trajectory dynamics: what planners plan through, a learned model or MuJoCo itself (the oracle).

`make_dynamics(model_or_name, robot)` owns every "oracle" decision: the name `oracle` (ORACLE) means
true MuJoCo physics and needs no data or model; a fitted one-step model is iterated by LearnedDynamics
(through the actions still on their way first, `DelayedDynamics`, for a model fitted with action_delay).
"""

from __future__ import annotations

from mjlearn.errors import ConfigError
from mjlearn.mpc.dynamics.base import OneStepModel, Prediction, TrajectoryDynamics
from mjlearn.mpc.dynamics.delay import DelayedDynamics
from mjlearn.mpc.dynamics.model import PROPAGATIONS, LearnedDynamics, Propagation
from mjlearn.mpc.dynamics.offset import OffsetEstimate, OffsetFreeDynamics, OffsetModel, default_window
from mjlearn.mpc.dynamics.oracle import OracleDynamics
from mjlearn.robots import Robot

ORACLE = "oracle"  # the model name that means true MuJoCo physics (the upper bound of any comparison)


def is_oracle(model_name: str) -> bool:
    """Whether a model name means true physics: no exploration, no fitting, no model file."""
    return model_name == ORACLE


def make_dynamics(
    model_or_name: OneStepModel | TrajectoryDynamics | str,
    robot: Robot,
    *,
    oracle_threads: int | None = None,
    oracle_physics_steps: int | None = None,
    propagation: Propagation | None = None,
    offset_window: int | None = None,
    seed: int = 0,
) -> TrajectoryDynamics:
    """The trajectory dynamics for a fitted model, for `ORACLE`, or a TrajectoryDynamics as it is.

    `offset_window`: a fitted model's predictions plus its mean one-step error over the last that many
    control steps (`OffsetFreeDynamics`, offset-free MPC); None: the model as it is. Raises
    ConfigError for any other name or object, and for an offset window on anything but a fitted model
    (the oracle is exact; a TrajectoryDynamics is used as given).
    """
    if offset_window is not None and not isinstance(model_or_name, OneStepModel):
        raise ConfigError("an offset window corrects a fitted model; the oracle and given dynamics take none")
    if isinstance(model_or_name, TrajectoryDynamics):
        return model_or_name
    if isinstance(model_or_name, str):
        if not is_oracle(model_or_name):
            raise ConfigError(
                f"only {ORACLE!r} names dynamics without a model; fit a model for {model_or_name!r} first"
            )
        return OracleDynamics(robot, threads=oracle_threads, physics_steps=oracle_physics_steps)
    if isinstance(model_or_name, OneStepModel):
        if offset_window is not None:
            dynamics = OffsetFreeDynamics(model_or_name, offset_window, propagation=propagation, seed=seed)
        else:
            dynamics = LearnedDynamics(model_or_name, propagation=propagation, seed=seed)
        delay = int(getattr(model_or_name, "action_delay", 0))
        return DelayedDynamics(dynamics, delay) if delay else dynamics
    raise ConfigError(
        f"dynamics must be a fitted model, {ORACLE!r} or a TrajectoryDynamics, got {type(model_or_name).__name__}"
    )


__all__ = [
    "ORACLE",
    "DelayedDynamics",
    "LearnedDynamics",
    "PROPAGATIONS",
    "OffsetEstimate",
    "OffsetFreeDynamics",
    "OffsetModel",
    "OneStepModel",
    "OracleDynamics",
    "Prediction",
    "Propagation",
    "TrajectoryDynamics",
    "default_window",
    "is_oracle",
    "make_dynamics",
]
