"""MuJoCo's physics against analytic values: hover equilibrium, the mixers of eqs. (5)-(6), the
Ionocraft's missing yaw authority, and the 12-state of eq. (10)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from rounding import EPS, sum_rounding

from mjlearn.robots import load_robot
from mjlearn.robots.state import EULER, qpos_qvel_from_state, quat_to_matrix, state_from_qpos_qvel

ROBOTS = ("crazyflie", "ionocraft")


def _hover_data(name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    robot = load_robot(name)
    model = robot.model()
    data = mujoco.MjData(model)
    data.qpos[2] = robot.param("hover_height")
    data.qpos[3] = 1.0
    data.ctrl[:] = robot.hover_thrust
    return model, data


@pytest.mark.parametrize("name", ROBOTS)
def test_hover_thrust_is_mg_over_4_from_the_mjcf_mass(name: str) -> None:
    robot = load_robot(name)
    inertial = ET.parse(robot.xml_path).getroot().find(".//body/inertial")
    mass = float(inertial.get("mass"))
    np.testing.assert_allclose(robot.hover_thrust, mass * 9.81 / 4, rtol=1e-12)
    model = robot.model()
    np.testing.assert_allclose(model.key("hover").ctrl, robot.hover_thrust, rtol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_hover_is_an_equilibrium(name: str) -> None:
    """At the derived hover thrust and zero velocity, linear and angular accelerations vanish."""
    model, data = _hover_data(name)
    mujoco.mj_forward(model, data)
    assert np.abs(data.qacc).max() < 1e-9 * 9.81
    data.ctrl[:] *= 1.01  # and it is a balance, not a coincidence: 1% more thrust lifts
    mujoco.mj_forward(model, data)
    assert data.qacc[2] == pytest.approx(0.01 * 9.81, rel=1e-9)


def _eq5_mixer(model: mujoco.MjModel) -> np.ndarray:
    """Eqs. (5)/(6) from the site positions and gears: rows [T_z, tau_z, tau_y, tau_x] per newton."""
    columns = []
    for i in range(model.nu):
        x, y, _ = model.site_pos[model.actuator_trnid[i, 0]]
        gear = model.actuator_gear[i]
        columns.append((gear[2], gear[5], -x * gear[2], y * gear[2]))  # r x F for F along body z
    return np.array(columns).T


@pytest.mark.parametrize("name", ROBOTS)
def test_mixer_is_eq5_from_sites_and_gears(name: str) -> None:
    robot = load_robot(name)
    expected = _eq5_mixer(robot.model())
    # a few roundings of each row's largest entry (rows differ by 40x: thrust and arm x thrust)
    rounding = 4 * EPS * np.abs(expected).max(axis=1, keepdims=True)
    assert np.all(np.abs(robot.mixer - expected) <= rounding), robot.mixer - expected
    arm, c = expected[2, 0], abs(expected[1, 0])
    pattern = np.array(
        [[1, 1, 1, 1], [-c, c, -c, c], [arm, arm, -arm, -arm], [-arm, arm, arm, -arm]]
    )  # eq. (5) / (6)
    np.testing.assert_allclose(expected, pattern, rtol=1e-12)
    if name == "ionocraft":
        assert np.all(robot.mixer[1] == 0.0)


def test_ionocraft_thrusters_never_torque_about_body_z() -> None:
    robot = load_robot("ionocraft")
    model = robot.model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(50):
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        data.ctrl[:] = rng.uniform(robot.ctrl_low, robot.ctrl_high)
        mujoco.mj_forward(model, data)
        assert data.qfrc_actuator[5] == 0.0  # the free joint's body-z torque, exactly
        quat = rng.normal(size=4)
        data.qpos[3:7] = quat / np.linalg.norm(quat)
        mujoco.mj_forward(model, data)
        assert abs(data.qfrc_actuator[5]) <= 1e-12 * abs(data.qfrc_actuator[3:5]).max()


def _input_to_yaw_rate(name: str) -> np.ndarray:
    """Row of MuJoCo's finite-difference B at hover mapping thrusts to the next yaw rate."""
    model, data = _hover_data(name)
    mujoco.mj_forward(model, data)
    nv = model.nv
    a = np.zeros((2 * nv, 2 * nv))
    b = np.zeros((2 * nv, model.nu))
    mujoco.mjd_transitionFD(model, data, 1e-6 * load_robot(name).ctrl_high[0], True, a, b, None, None)
    return b[nv + 5]  # velocity block, body angular velocity about z


def test_only_the_crazyflie_can_reach_yaw_rate() -> None:
    assert np.all(_input_to_yaw_rate("ionocraft") == 0.0)
    crazyflie = _input_to_yaw_rate("crazyflie")
    inertia_z = load_robot("crazyflie").inertia[2]
    expected = 0.002 * np.array([-1, 1, -1, 1]) * 0.0251 / inertia_z  # dt tau_z / I_zz per newton
    np.testing.assert_allclose(crazyflie, expected, rtol=1e-4)


def _random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    states = rng.normal(size=(n, 12))
    states[:, EULER] = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(n, 3))
    return states


def test_state_round_trip_is_exact() -> None:
    states = _random_states(np.random.default_rng(1), 500)
    qpos, qvel = qpos_qvel_from_state(states)
    # a dozen trig and product roundings each way, amplified up to 1 / cos(pitch) near |pitch| = 1.5
    terms = int(16 / np.cos(1.5))
    atol = sum_rounding(states, terms=terms)
    np.testing.assert_allclose(state_from_qpos_qvel(qpos, qvel), states, rtol=0, atol=atol)
    again = qpos_qvel_from_state(state_from_qpos_qvel(qpos, qvel))
    np.testing.assert_allclose(again[0], qpos, rtol=0, atol=sum_rounding(qpos, terms=terms))
    np.testing.assert_allclose(again[1], qvel, rtol=0, atol=sum_rounding(qvel, terms=terms))


@pytest.mark.parametrize("name", ROBOTS)
def test_body_velocities_agree_with_mujoco(name: str) -> None:
    """v = R^T v_world and omega match mj_objectVelocity in the body frame, and the gyro reads omega."""
    model = load_robot(name).model()
    data = mujoco.MjData(model)
    body = model.body(load_robot(name).body).id
    for state in _random_states(np.random.default_rng(2), 20):
        data.qpos[:7], data.qvel[:6] = qpos_qvel_from_state(state)
        mujoco.mj_forward(model, data)
        local = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, local, 1)
        np.testing.assert_allclose(local[3:6], state[3:6], atol=1e-10)  # linear, body frame
        np.testing.assert_allclose(local[0:3], state[9:12], atol=1e-10)  # angular, body frame
        np.testing.assert_allclose(data.sensor("gyro").data, state[9:12], atol=1e-10)
        rotation = quat_to_matrix(data.qpos[3:7])
        # unit entries, each a few products of the quaternion's: a few roundings each way
        np.testing.assert_allclose(
            rotation, data.xmat[body].reshape(3, 3), rtol=0, atol=sum_rounding(1.0, 16)
        )
        np.testing.assert_allclose(rotation.T @ data.qvel[0:3], state[3:6], atol=1e-10)
