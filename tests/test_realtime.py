"""Real-time MPC: the calibration keeps the configured N where it fits the period, halves it down to the
floor where nothing does, and says which."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401 (one torch thread: a fixture)

from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment
from mjlearn.models import make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.mpc.realtime import MIN_SAMPLES, calibrate
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.suite.objectives import make_objective


def controller(samples: int) -> MPCController:
    robot = load_robot("crazyflie")
    model = make_model("lstsq", robot.name, STATE_NAMES)
    model.fit(flight("crazyflie", episodes=2, steps=50))
    planner = make_planner("mppi", robot, samples=samples, seed=3)
    objective = make_objective("hover", robot, STATE_NAMES)
    return MPCController(robot, make_dynamics(model, robot), planner, objective, device=torch.device("cpu"))


def test_a_period_the_decision_fits_keeps_the_configured_samples():
    mpc = controller(64)
    calibration = calibrate(mpc, period_s=60.0)
    assert calibration.meets_period and calibration.samples == 64 == mpc.planner.config.samples
    assert [n for n, _ in calibration.tried] == [64]
    assert mpc.planner.config.seed == 3 and not mpc.latencies_ms  # reset before the flight


def test_a_period_nothing_fits_halves_to_the_floor_and_says_so():
    mpc = controller(100)
    calibration = calibrate(mpc, period_s=1e-9)
    assert not calibration.meets_period
    assert [n for n, _ in calibration.tried] == [100, 50, 25, MIN_SAMPLES]
    assert calibration.samples == MIN_SAMPLES == mpc.planner.config.samples
    assert calibration.to_json()["tried"]["100"] > 0


def test_a_realtime_run_records_the_samples_it_flew_and_whether_they_met_the_period(tmp_path):
    config = RunConfig(
        robot="ionocraft",
        model="lstsq",
        video=False,
        seconds=0.01,
        explore_episodes=2,
        explore_steps=20,
        eval_episodes=1,
        realtime=True,
    )
    metrics = run_experiment(config, tmp_path / "run")
    realtime = metrics["realtime"]
    assert metrics["mpc_samples"] == realtime["samples"] <= realtime["configured"] == 50
    assert realtime["meets_period"] == (realtime["decision_ms"] <= realtime["margin"] * realtime["period_ms"])
    fixed = run_experiment(dataclasses.replace(config, realtime=False), tmp_path / "fixed")
    assert fixed["mpc_samples"] == 50 and "realtime" not in fixed


def test_realtime_is_refused_for_a_controller_without_samples():
    with pytest.raises(ConfigError, match="--realtime"):
        RunConfig(robot="crazyflie", model="oracle", controller="pid", realtime=True)
