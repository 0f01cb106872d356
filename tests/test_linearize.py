"""Least squares on noisy-PID hover data against MuJoCo's own linearisation at hover.

MuJoCo's mjd_transitionFD Jacobians, composed over the control step and mapped into the 12-state,
match the small-angle textbook couplings (g dt, dt / m, l dt / I) to 1e-4. lstsq fitted on ground-truth
hover data recovers them. Measured relative errors (seed 0): Crazyflie at sigma 3 mN, 10 x 5 s:
pitch -> vx 0.3 %, roll -> vy 0.9 %, thrust -> vz 1.2 %, torques -> rates < 0.02 %. Ionocraft at its
exploration sigma (25 uN), 20 x 0.5 s: pitch -> vx 3.7 %, roll -> vy 0.9 % (its body rates reach
~1 rad/s, so the bilinear omega x v term is a few % of g * tilt and least squares absorbs part of it),
thrust -> vz 0.02 %, torques -> rates < 0.001 %. Tolerances sit above these with margin.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)
from rounding import sum_rounding

from mjlearn.models import make_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.linearize import dominant_couplings, expected_couplings, hover_linearization

# robot -> (data: episodes, steps, sigma), tolerance per coupling kind
CASES = {
    "crazyflie": ((10, 250, 3e-3), {"tilt": 0.02, "thrust": 0.03, "rate": 0.002}),
    "ionocraft": ((20, 500, None), {"tilt": 0.08, "thrust": 0.002, "rate": 0.002}),
}
FD_STEP = 1e-6  # hover_linearization's finite-difference step
KIND = {
    "pitch->vx": "tilt",
    "roll->vy": "tilt",
    "thrust->vz": "thrust",
    "roll_torque->wx": "rate",
    "pitch_torque->wy": "rate",
}


def _relative(a: dict, b: dict) -> dict:
    return {k: abs(a[k] - b[k]) / abs(b[k]) for k in b}


@pytest.mark.parametrize("robot_name", sorted(CASES))
def test_mujoco_linearization_matches_the_textbook_couplings(robot_name):
    robot = load_robot(robot_name)
    lin = hover_linearization(robot, eps=FD_STEP)
    a, b = lin.delta_form()
    errors = _relative(dominant_couplings(a, b, robot), expected_couplings(robot))
    assert max(errors.values()) < 1e-4, errors
    s = STATE_NAMES.index
    assert abs(lin.A[s("x"), s("vx")] - robot.control_dt) < 1e-9  # position integrates velocity
    # centred differences of positions: their rounding (eps |x|) over the step 2 h, a few times
    atol = sum_rounding(lin.state[:3], terms=4) / FD_STEP
    np.testing.assert_allclose(lin.A[:3, :3], np.eye(3), rtol=0, atol=atol)


@pytest.mark.parametrize("robot_name", sorted(CASES))
def test_lstsq_on_hover_data_agrees_with_mujoco_linearization(robot_name):
    (episodes, steps, sigma), tolerance = CASES[robot_name]
    robot = load_robot(robot_name)
    data = flight(robot_name, episodes=episodes, steps=steps, sigma=sigma)
    data = dataclasses.replace(data, observations=data.states)  # the ground-truth 12-state
    model = make_model("lstsq", robot_name, STATE_NAMES)
    model.fit(data)
    learned = dominant_couplings(model.A.numpy(), model.B.numpy(), robot)
    errors = _relative(learned, dominant_couplings(*hover_linearization(robot).delta_form(), robot))
    for name, error in errors.items():
        assert error < tolerance[KIND[name]], (name, f"{error:.2%}", errors)
