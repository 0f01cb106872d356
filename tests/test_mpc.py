"""The MPC controller: flies through the loop, falls back on NaN, records latency and predictions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from toy_dynamics import NaNModel, double_integrator

import mjlearn  # noqa: F401
from mjlearn import suite
from mjlearn.errors import ConfigError
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics, OracleDynamics
from mjlearn.mpc.planners import DEFAULT_PLANNER, make_planner
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.suite.objectives import make_objective

CRAZYFLIE = load_robot("crazyflie")


class Positions(BaseCallback):
    def on_episode_start(self, env, observation) -> None:
        self.target = env.task.target
        self.offsets = [observation["state"][0:3] - self.target]

    def after_control_step(self, transition) -> None:
        self.offsets.append(transition.next_observation["state"][0:3] - self.target)


def test_nan_model_falls_back_to_hover_and_counts_it():
    model = NaNModel(torch.eye(12), torch.zeros(12, 4), CRAZYFLIE.hover_thrust)
    for name in ("shooting", "random", "cem", "mppi"):
        controller = MPCController(
            CRAZYFLIE,
            LearnedDynamics(model),
            make_planner(name, CRAZYFLIE, samples=20, horizon=3),
            make_objective("hover", CRAZYFLIE, STATE_NAMES),
        )
        record = run_episode(
            suite.load("crazyflie", "hover", task_kwargs={"random": 0}), controller, seconds=0.1
        )
        assert record.end_reason == "time_limit" and record.steps == 5
        assert controller.fallbacks == 5, name
        np.testing.assert_array_equal(controller.act({"state": np.zeros(12)}), CRAZYFLIE.hover_thrust)


def test_learned_model_mpc_records_latency_and_the_chosen_plans_prediction():
    model = double_integrator(CRAZYFLIE, dt=CRAZYFLIE.control_dt)
    controller = MPCController(
        CRAZYFLIE,
        LearnedDynamics(model),
        make_planner("mppi", CRAZYFLIE, samples=50, horizon=6),
        make_objective("hover", CRAZYFLIE, STATE_NAMES),
    )
    x = np.zeros(12)
    x[2] = 0.9
    action = controller.act({"state": x})
    assert (
        action.shape == (4,)
        and np.all(action >= CRAZYFLIE.ctrl_low)
        and np.all(action <= CRAZYFLIE.ctrl_high)
    )
    assert action.sum() > CRAZYFLIE.hover_thrust.sum()  # 10 cm low: it pushes up
    assert len(controller.latencies_ms) == 1 and controller.mpc_ms_median > 0
    assert controller.predicted[0].shape == (6, 12) and controller.fallbacks == 0
    controller.reset()
    assert controller.latencies_ms == [] and controller.predicted == []


def test_mismatched_variables_are_refused():
    with pytest.raises(ConfigError, match="variables"):
        MPCController(
            CRAZYFLIE,
            OracleDynamics(CRAZYFLIE, threads=1),
            make_planner("shooting", CRAZYFLIE),
            make_objective("hover", CRAZYFLIE, ("z", "vz")),
        )
    controller = MPCController(
        CRAZYFLIE,
        OracleDynamics(CRAZYFLIE, threads=1),
        make_planner("shooting", CRAZYFLIE, samples=4, horizon=2),
        make_objective("hover", CRAZYFLIE, None),
    )
    with pytest.raises(ConfigError, match="shape"):
        controller.act({"state": np.zeros(9)})


def test_oracle_mpc_holds_the_crazyflie_in_hover():
    robot = CRAZYFLIE
    controller = MPCController(
        robot,
        OracleDynamics(robot),
        make_planner(DEFAULT_PLANNER, robot, samples=40),
        make_objective("hover", robot, None),
    )
    positions = Positions()
    env = suite.load("crazyflie", "hover", task_kwargs={"random": 1})
    record = run_episode(env, controller, [positions], seconds=1.0)
    offsets = np.linalg.norm(np.array(positions.offsets), axis=1)
    assert record.end_reason == "time_limit" and controller.fallbacks == 0
    assert offsets.max() < 0.2 and offsets[-1] < offsets[0] + 0.02
