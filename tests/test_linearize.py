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
from pathlib import Path

import mujoco
import numpy as np
import pytest
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)
from rounding import sum_rounding

from mjlearn import suite
from mjlearn.controllers.lqr import HoverModel, LQRController, lqr_gain, lqr_weights
from mjlearn.models import make_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.linearize import dominant_couplings, expected_couplings, hover_linearization
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder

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


def test_an_rk4_robot_is_linearised_on_euler_and_its_lqr_holds_hover():
    """Menagerie's cf2 flies RK4, which mjd_transitionFD refuses: its copy on Euler gives the control
    step's velocity and rate Jacobians of the RK4 steps it flies, and an LQR on them hovers it."""
    path = Path(__file__).parent / "menagerie" / "cf2.xml"
    robot = load_robot(path)
    model = robot.model()
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    lin = hover_linearization(robot)
    assert lin.integrator == "EULER"
    data = mujoco.MjData(model)
    actuators = [model.actuator(name).id for name in robot.actuators]

    def control_step(ctrl: np.ndarray) -> np.ndarray:  # (world velocity, body rates) after one RK4 step
        mujoco.mj_resetData(model, data)
        data.qpos[0:7] = (*lin.state[:3], 1.0, 0.0, 0.0, 0.0)
        data.ctrl[actuators] = ctrl
        for _ in range(robot.n_substeps):
            mujoco.mj_step(model, data)
        return data.qvel[0:6].copy()

    steps = 1e-4 * (robot.ctrl_high - robot.ctrl_low)
    rk4 = np.stack(
        [
            (
                control_step(lin.action + np.eye(4)[i] * steps[i])
                - control_step(lin.action - np.eye(4)[i] * steps[i])
            )
            / (2 * steps[i])
            for i in range(4)
        ],
        axis=1,
    )
    # A command's direct effect (thrust on vz, a moment on its rate) is a constant acceleration over the
    # step, which both integrators carry alike (measured 1e-6 relative); a chained one (a moment through
    # the tilt it builds on vx, vy) is integrated twice more, where Euler is off by O(1 / substeps)
    # (measured 1 %)
    direct = [STATE_NAMES.index(n) for n in ("vz", "wx", "wy", "wz")]
    chained = [STATE_NAMES.index(n) for n in ("vx", "vy")]
    for rows, tolerance in ((direct, 1e-4), (chained, 1.0 / robot.n_substeps)):
        velocity = [STATE_NAMES.index(n) for n in ("vx", "vy", "vz", "wx", "wy", "wz")]
        measured = rk4[[velocity.index(r) for r in rows]]
        error = np.abs(lin.B[rows] - measured).max(axis=1)
        assert np.all(error <= tolerance * np.abs(measured).max(axis=1))
    # its moments reach 1e-5 N m at full command: Bryson's weights alone ask more than that of them even
    # from the starts robots.start_spread narrows for it, and the LQR raises those weights until its
    # commands fit (lqr_gain)
    model = HoverModel.from_linearization(lin)
    gain = lqr_gain(robot, model)
    bryson = lqr_weights(robot)[1]
    assert np.all(gain.r >= bryson) and gain.r[1] > bryson[1]
    for seed in range(3):
        env = suite.load(
            str(path), "hover", task_kwargs={"random": seed}, environment_kwargs={"time_limit": 10.0}
        )
        recorder = Recorder()
        record = run_episode(env, LQRController(robot, model), [recorder])
        offsets = recorder.dataset().states[:, :3] - env.task.target
        assert record.end_reason == "time_limit"
        last_second = offsets[-round(1.0 / robot.control_dt) :]  # after the approach from its random start
        assert np.sqrt(np.mean(np.sum(last_second**2, axis=1))) <= robot.size / 2
