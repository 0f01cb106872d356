"""Sampling planners for MPC: shooting (Algorithm 1), random, CEM, MPPI and iCEM, on any trajectory dynamics.

`make_planner(name, robot, **overrides)` builds one with the robot's defaults (`planner_config`); the
dynamics they plan through (a learned model or the oracle) come from `mjlearn.mpc.dynamics`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.mpc.planners.base import Plan, Planner, PlannerConfig
from mjlearn.mpc.planners.cem import CEMPlanner
from mjlearn.mpc.planners.icem import ICEMPlanner
from mjlearn.mpc.planners.mppi import MPPIPlanner
from mjlearn.mpc.planners.shooting import RandomPlanner, ShootingPlanner
from mjlearn.robots import Robot

PLANNERS: dict[str, type[Planner]] = {
    "shooting": ShootingPlanner,
    "random": RandomPlanner,
    "cem": CEMPlanner,
    "mppi": MPPIPlanner,
    "icem": ICEMPlanner,
}
# Settings a planner starts from unless overridden (the robot's tuned N, T, sigma apply to all).
PLANNER_DEFAULTS: dict[str, dict[str, object]] = {
    "icem": {"iterations": 3, "smoothing": 0.1},  # Pinneri et al.: 3-4 iterations, momentum alpha 0.1
}
DEFAULT_PLANNER = "random"  # held both robots in hover on the oracle (README: MPC, planners and objectives)


@dataclass(frozen=True)
class RobotDefaults:
    """Planner settings tuned on the oracle for one robot (the hover task, 10 seeds)."""

    samples: int  # N
    horizon: int  # T, control steps
    sigma_fraction: float  # sigma_u as a fraction of the robot's exploration_sigma
    correlation: float  # step-to-step correlation of the sampled noise


# Crazyflie: 0.3 s horizon (at 0.2 s one seed in 10 swung into a growing roll/pitch oscillation and
# tipped over), sigma 2 mN (20% of its 10 mN exploration sigma: per-step noise of the full 10 mN tumbles
# it within the horizon), correlated noise (a tilt held long enough to move it back faster).
# Ionocraft: Table I's N = 50 and sigma 25 uN, horizon 20 ms, white noise.
ROBOT_DEFAULTS = {
    "crazyflie": RobotDefaults(samples=100, horizon=15, sigma_fraction=0.2, correlation=0.8),
    "ionocraft": RobotDefaults(samples=50, horizon=20, sigma_fraction=1.0, correlation=0.0),
}
_HORIZON_SECONDS = 0.3  # other robots: this horizon, and the Crazyflie's N and sigma fraction


def robot_defaults(robot: Robot) -> RobotDefaults:
    """The tuned defaults of a shipped robot; for any other MJCF, the Crazyflie's scaled to its control step."""
    steps = max(1, round(_HORIZON_SECONDS / robot.control_dt))
    return ROBOT_DEFAULTS.get(
        robot.name, RobotDefaults(samples=100, horizon=steps, sigma_fraction=0.2, correlation=0.8)
    )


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
    "ROBOT_DEFAULTS",
    "CEMPlanner",
    "ICEMPlanner",
    "MPPIPlanner",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RandomPlanner",
    "RobotDefaults",
    "ShootingPlanner",
    "make_planner",
    "planner_config",
    "register_planner",
    "robot_defaults",
]
