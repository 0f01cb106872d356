"""Sampling planners for MPC: shooting (Algorithm 1), random, CEM, MPPI and iCEM, on any trajectory dynamics.

`make_planner(name, robot, **overrides)` builds one with the robot's derived settings (`planner_config`,
`mjlearn.robots.settings`); the dynamics they plan through (a learned model or the oracle) come from
`mjlearn.mpc.dynamics`.
"""

from __future__ import annotations

import dataclasses

from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.mpc.planners.base import Plan, Planner, PlannerConfig
from mjlearn.mpc.planners.cem import CEMPlanner
from mjlearn.mpc.planners.icem import ICEMPlanner
from mjlearn.mpc.planners.mppi import MPPIPlanner
from mjlearn.mpc.planners.shooting import RandomPlanner, ShootingPlanner
from mjlearn.robots import Robot
from mjlearn.robots.settings import DEFAULT_PLANNER, robot_settings

PLANNERS: dict[str, type[Planner]] = {
    "shooting": ShootingPlanner,
    "random": RandomPlanner,
    "cem": CEMPlanner,
    "mppi": MPPIPlanner,
    "icem": ICEMPlanner,
}
# Settings a planner starts from unless overridden (the robot's N, T, sigma apply to all).
PLANNER_DEFAULTS: dict[str, dict[str, object]] = {
    "icem": {"iterations": 3, "smoothing": 0.1},  # Pinneri et al.: 3-4 iterations, momentum alpha 0.1
}


def planner_config(name: str, robot: Robot, **overrides) -> PlannerConfig:
    """The default config of planner `name` for `robot` (its settings' planner_samples, planner_horizon,
    planner_sigma, planner_correlation), with `overrides` applied (ConfigError if invalid)."""
    if name not in PLANNERS:
        raise UnknownNameError("planner", name, PLANNERS)
    fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ConfigError(f"unknown planner settings {unknown}: expected some of {sorted(fields)}")
    settings = robot_settings(robot)  # derived from the compiled model, or read from its <custom>
    defaults = {
        "samples": settings["planner_samples"],
        "horizon": settings["planner_horizon"],
        "sigma": settings["planner_sigma"],
        "iterations": 2 if name == "cem" else 1,
        "correlation": settings["planner_correlation"],
        **PLANNER_DEFAULTS.get(name, {}),
    }
    chosen = {**defaults, **overrides}
    samples = chosen["samples"]
    chosen.setdefault("elites", max(1, min(20, samples // 5)) if isinstance(samples, int) else 20)
    return PlannerConfig(**chosen)


def make_planner(name: str, robot: Robot, **overrides) -> Planner:
    """Planner `name` for `robot` with its defaults, e.g. make_planner("shooting", robot, samples=50)."""
    config = planner_config(name, robot, **overrides)
    return PLANNERS[name](robot, config)


def register_planner(name: str, cls: type[Planner]) -> None:
    """Add a planner class (a Planner subclass taking (robot, PlannerConfig))."""
    PLANNERS[name] = cls


__all__ = [
    "DEFAULT_PLANNER",
    "PLANNERS",
    "PLANNER_DEFAULTS",
    "CEMPlanner",
    "ICEMPlanner",
    "MPPIPlanner",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RandomPlanner",
    "ShootingPlanner",
    "make_planner",
    "planner_config",
    "register_planner",
]
