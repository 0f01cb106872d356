"""Sampling planners for MPC: shooting (Algorithm 1), random, CEM and MPPI, on any trajectory dynamics.

`make_planner(name, robot, **overrides)` builds one with the robot's defaults (`planner_config`); the
dynamics they plan through (a learned model or the oracle) come from `mjlearn.dynamics`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.planners.base import Plan, Planner, PlannerConfig
from mjlearn.planners.cem import CEMPlanner
from mjlearn.planners.mppi import MPPIPlanner
from mjlearn.planners.shooting import RandomPlanner, ShootingPlanner
from mjlearn.robots import Robot

PLANNERS: dict[str, type[Planner]] = {
    "shooting": ShootingPlanner,
    "random": RandomPlanner,
    "cem": CEMPlanner,
    "mppi": MPPIPlanner,
}
DEFAULT_PLANNER = "random"  # the Ionocraft's planner; each robot's own is `default_planner(robot)`


@dataclass(frozen=True)
class RobotDefaults:
    """Planner settings tuned for one robot (the hover task, seeds 0-9; docs/results.md)."""

    planner: str  # the planner `mjlearn run` flies unless --planner says otherwise
    samples: int  # N
    horizon: int  # T, control steps
    sigma_fraction: float  # sigma_u as a fraction of the robot's exploration_sigma
    correlation: float  # step-to-step correlation of the sampled noise


# Crazyflie: CEM with N = 300 (2 rounds, 20 elites): with the hover terminal cost it holds the MLP at
# about half the position RMS of random shooting with N = 100, whose best-of-N first action is a fresh
# 2 mN of noise every step (docs/results.md, "Precise hover"); 0.3 s horizon (at 0.2 s one seed in 10
# swung into a growing roll/pitch oscillation and tipped over), sigma 2 mN (20% of its 10 mN exploration
# sigma: per-step noise of the full 10 mN tumbles it within the horizon), correlated noise (a tilt held
# long enough to move it back faster). Ionocraft: Table I's N = 50 and sigma 25 uN, horizon 20 ms,
# white noise, random shooting (with the terminal cost it holds the LQR's precision).
ROBOT_DEFAULTS = {
    "crazyflie": RobotDefaults(planner="cem", samples=300, horizon=15, sigma_fraction=0.2, correlation=0.8),
    "ionocraft": RobotDefaults(planner="random", samples=50, horizon=20, sigma_fraction=1.0, correlation=0.0),
}
_HORIZON_SECONDS = 0.3  # other robots: this horizon, and the Crazyflie's planner, N and sigma fraction


def robot_defaults(robot: Robot) -> RobotDefaults:
    """The tuned defaults of a shipped robot; for any other MJCF, the Crazyflie's scaled to its control step."""
    if robot.name in ROBOT_DEFAULTS:
        return ROBOT_DEFAULTS[robot.name]
    steps = max(1, round(_HORIZON_SECONDS / robot.control_dt))
    return dataclasses.replace(ROBOT_DEFAULTS["crazyflie"], horizon=steps)


def default_planner(robot: Robot) -> str:
    """The planner `mjlearn run` flies `robot` with unless told otherwise."""
    return robot_defaults(robot).planner


def planner_config(name: str, robot: Robot, **overrides) -> PlannerConfig:
    """The default config of planner `name` for `robot`, with `overrides` applied (ConfigError if invalid)."""
    if name not in PLANNERS:
        raise UnknownNameError("planner", name, PLANNERS)
    fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ConfigError(f"unknown planner settings {unknown}: expected some of {sorted(fields)}")
    tuned = robot_defaults(robot)
    defaults = {
        "samples": tuned.samples,
        "horizon": tuned.horizon,
        "sigma": tuned.sigma_fraction * robot.param("exploration_sigma"),
        "iterations": 2 if name == "cem" else 1,
        "correlation": tuned.correlation,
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
    "ROBOT_DEFAULTS",
    "CEMPlanner",
    "MPPIPlanner",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RandomPlanner",
    "RobotDefaults",
    "ShootingPlanner",
    "default_planner",
    "make_planner",
    "planner_config",
    "register_planner",
    "robot_defaults",
]
