"""The MPC a run flies, built in one place from the run's settings: its planner on the model's dynamics
(or the oracle's), its objective, and the corrections the settings ask for (the hover terminal cost,
the LQR guide, the offset-free window).

The settings are a run config (mjlearn.experiments.config.RunConfig) read through `MPCSettings`: the
experiments layer sits above this one, so this module names what it reads rather than importing it.
"""

from __future__ import annotations

import functools
from typing import Protocol

import torch

from mjlearn.controllers.lqr import HoverModel, LQRController, terminal_matrix
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics, make_dynamics
from mjlearn.mpc.dynamics.offset import default_window
from mjlearn.mpc.planners import PLANNERS, PlannerConfig
from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.linearize import hover_linearization
from mjlearn.suite.objectives import HOVER_COSTED, make_objective


class MPCSettings(Protocol):
    """What the MPC reads of a resolved run config."""

    model: str
    planner: str
    objective: str
    seed: int
    terminal_cost: bool
    lqr_guide: bool
    offset_free: bool
    offset_window: int | None
    sim_threads: int | None
    oracle_physics_steps: int | None

    def planner_settings(self, robot: Robot, **first: object) -> PlannerConfig: ...


def offset_window(settings: MPCSettings, robot: Robot) -> int | None:
    """The offset-free window a flight uses: None when the correction is off."""
    if not settings.offset_free:
        return None
    return settings.offset_window or default_window(robot)


def planning_hover_model(settings: MPCSettings, robot: Robot, model) -> HoverModel | None:
    """The planning model's own linearisation at hover (MuJoCo's for the oracle, finite differences of
    the fitted model's mean prediction otherwise), which the MPC's terminal cost and LQR guide are
    designed on; None when the flight is not costed by the hover objective (hover, track, disturb) on
    the 12-state."""
    variables = STATE_NAMES if model is None else tuple(model.variables)
    if settings.objective not in HOVER_COSTED or variables != STATE_NAMES:
        return None
    if model is None:
        return HoverModel.from_linearization(hover_linearization(robot))
    return HoverModel.from_dynamics(
        LearnedDynamics(model, propagation="mean"), robot, robot.hover_position, settings.model
    )


def make_mpc(
    settings: MPCSettings,
    robot: Robot,
    model,
    device: torch.device,
    observation_key: str = "measured",
    seed: int | None = None,
) -> MPCController:
    """MPC with the settings' planner and objective on `model`'s dynamics (the oracle when `model` is
    None), reading `observation_key`; `seed` replaces the planner's seed (default: the settings'; a
    planner option `seed` beats both). The hover terminal cost, the LQR guide and the offset-free
    correction join when the settings ask for them."""
    variables = model.variables if model is not None else None
    objective = make_objective(settings.objective, robot, variables=variables, target=robot.hover_position)
    wants_hover = settings.terminal_cost or settings.lqr_guide
    hover = planning_hover_model(settings, robot, model) if wants_hover else None
    if settings.terminal_cost and hover is not None:
        objective = objective.with_terminal(terminal_matrix(robot, hover))
    planner_seed = settings.seed if seed is None else seed
    planner = PLANNERS[settings.planner](robot, settings.planner_settings(robot, seed=planner_seed))
    dynamics = make_dynamics(
        settings.model if model is None else model,
        robot,
        oracle_threads=settings.sim_threads,
        oracle_physics_steps=settings.oracle_physics_steps,
        offset_window=None if model is None else offset_window(settings, robot),
        seed=planner_seed,
    )
    guide = None
    if settings.lqr_guide and hover is not None:
        lqr = LQRController(robot, hover, robot.hover_position)
        guide = functools.partial(lqr.plan, horizon=planner.config.horizon)
    return MPCController(
        robot, dynamics, planner, objective, observation_key=observation_key, device=device, guide=guide
    )
