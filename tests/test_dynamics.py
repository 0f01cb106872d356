"""mjlearn.mpc.dynamics: make_dynamics owns the oracle decision; MPC takes trajectory dynamics only."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from processes import DEADLINE_S
from rounding import sum_rounding
from toy_dynamics import double_integrator

import mjlearn  # noqa: F401
from mjlearn.errors import ConfigError
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import ORACLE, LearnedDynamics, OracleDynamics, is_oracle, make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES, wrap_angle
from mjlearn.suite.objectives import make_objective

CRAZYFLIE = load_robot("crazyflie")


def test_make_dynamics_names_the_oracle_wraps_models_and_passes_dynamics_through():
    oracle = make_dynamics(ORACLE, CRAZYFLIE, oracle_threads=1)
    assert isinstance(oracle, OracleDynamics) and is_oracle("oracle") and not is_oracle("mlp")
    learned = make_dynamics(double_integrator(CRAZYFLIE), CRAZYFLIE)
    assert isinstance(learned, LearnedDynamics) and learned.variables == STATE_NAMES
    assert make_dynamics(learned, CRAZYFLIE) is learned
    with pytest.raises(ConfigError, match="fit a model for 'mlp'"):
        make_dynamics("mlp", CRAZYFLIE)
    with pytest.raises(ConfigError, match="got int"):
        make_dynamics(3, CRAZYFLIE)


def test_mpc_refuses_a_bare_model():
    with pytest.raises(ConfigError, match="TrajectoryDynamics"):
        MPCController(
            CRAZYFLIE,
            double_integrator(CRAZYFLIE),
            make_planner("random", CRAZYFLIE),
            make_objective("hover", CRAZYFLIE, STATE_NAMES),
        )


def test_one_wrap_angle_for_numpy_torch_and_floats():
    angles = np.array([-7.0, -np.pi, 0.0, np.pi, 3.5, 10.0])
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    # wrapping subtracts a multiple of 2 pi: a few roundings of |angle| + pi, and cos's own
    atol = sum_rounding(np.abs(angles) + np.pi, terms=4)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), rtol=0, atol=atol)
    np.testing.assert_allclose(wrap_angle(torch.from_numpy(angles)).numpy(), wrapped)
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)


def test_importing_mjlearn_leaves_the_users_matplotlib_backend_alone():
    code = (
        "import matplotlib; matplotlib.use('svg'); import mjlearn.evaluation, mjlearn.experiments.run; "
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 0, done.stderr[-2000:]
