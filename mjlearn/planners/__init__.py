"""Sampling planners for MPC: shooting (Algorithm 1), random, CEM and MPPI, on any trajectory dynamics.

`make_planner(name, robot, **overrides)` builds one with the robot's defaults (`planner_config`);
`ModelDynamics(model)` and `OracleDynamics(robot)` are the dynamics they plan through.
"""

from __future__ import annotations

import dataclasses

from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.planners.base import Plan, Planner, PlannerConfig
from mjlearn.planners.cem import CEMPlanner
from mjlearn.planners.dynamics import ModelDynamics, Prediction, TrajectoryDynamics
from mjlearn.planners.mppi import MPPIPlanner
from mjlearn.planners.oracle import OracleDynamics
from mjlearn.planners.shooting import RandomPlanner, ShootingPlanner
from mjlearn.robots import Robot

PLANNERS: dict[str, type[Planner]] = {
    "shooting": ShootingPlanner,
    "random": RandomPlanner,
    "cem": CEMPlanner,
    "mppi": MPPIPlanner,
}
DEFAULT_PLANNER = "mppi"  # the planner that held both robots in hover on the oracle (see README)

# Per-robot defaults, as multiples of the robot's own scales: the horizon in seconds (rounded to control
# steps) and sigma in multiples of the robot's exploration sigma. Tuned on the oracle (README).
_HORIZON_SECONDS = {"shooting": 0.2, "random": 0.2, "cem": 0.2, "mppi": 0.2}
_IONOCRAFT_HORIZON_STEPS = 20


def planner_config(name: str, robot: Robot, **overrides) -> PlannerConfig:
    """The default config of planner `name` for `robot`, with `overrides` applied (ConfigError if invalid)."""
    if name not in PLANNERS:
        raise UnknownNameError("planner", name, PLANNERS)
    fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ConfigError(f"unknown planner settings {unknown}: expected some of {sorted(fields)}")
    steps = max(1, round(_HORIZON_SECONDS[name] / robot.control_dt))
    if robot.name == "ionocraft":
        steps = _IONOCRAFT_HORIZON_STEPS
    defaults = {
        "samples": 200,
        "horizon": steps,
        "sigma": robot.param("exploration_sigma"),
        "iterations": 2 if name == "cem" else 1,
    }
    chosen = {**defaults, **overrides}
    chosen.setdefault("elites", max(1, min(20, chosen["samples"] // 5)) if isinstance(chosen["samples"], int) else 20)
    return PlannerConfig(**chosen)


def make_planner(name: str, robot: Robot, **overrides) -> Planner:
    """Planner `name` for `robot` with its defaults, e.g. make_planner("shooting", robot, samples=50)."""
    config = planner_config(name, robot, **overrides)
    return PLANNERS[name](robot, config)


def register_planner(name: str, cls: type[Planner]) -> None:
    """Add a planner class (a Planner subclass taking (robot, PlannerConfig))."""
    PLANNERS[name] = cls


__all__ = [
    "DEFAULT_PLANNER", "PLANNERS", "CEMPlanner", "MPPIPlanner", "ModelDynamics", "OracleDynamics", "Plan",
    "Planner", "PlannerConfig", "Prediction", "RandomPlanner", "ShootingPlanner", "TrajectoryDynamics",
    "make_planner", "planner_config", "register_planner",
]
