"""The robot layer: the shipped MJCF files match their spec, a new robot is a new file, and malformed
files fail with an error naming what is missing."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import scaled_quad
from rounding import sum_rounding

from mjlearn.errors import RobotSpecError, UnknownNameError
from mjlearn.robots import MODELS_XML, available_robots, load_robot

# name -> (mass kg, diaginertia, rotor offset m, max thrust N, yaw gear magnitude, physics s, control s)
SPEC = {
    "crazyflie": (0.027, (1.4e-5, 1.4e-5, 2.17e-5), 0.028, 0.149, 0.0251, 0.002, 0.02),
    "ionocraft": (6.7e-5, (5.5833e-10, 5.5833e-10, 1.1166e-9), 0.005, 0.00025, 0.0, 0.0001, 0.001),
}
_NAMED = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "jnt": mujoco.mjtObj.mjOBJ_JOINT,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "u": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
    "cam": mujoco.mjtObj.mjOBJ_CAMERA,
    "light": mujoco.mjtObj.mjOBJ_LIGHT,
}


def test_shipped_robots() -> None:
    assert set(SPEC) <= set(available_robots())


@pytest.mark.parametrize("name", sorted(SPEC))
def test_mjcf_matches_spec(name: str) -> None:
    mass, inertia, arm, max_thrust, yaw, physics_dt, control_dt = SPEC[name]
    robot = load_robot(name)
    model = robot.model()
    body = model.body(robot.body)
    assert model.njnt == 1 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.jnt_bodyid[0] == body.id
    assert robot.mass == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(model.body_inertia[body.id], inertia, rtol=1e-12)
    assert robot.physics_dt == physics_dt and robot.control_dt == pytest.approx(control_dt, rel=1e-12)
    expected_xy = [(-arm, -arm), (-arm, arm), (arm, arm), (arm, -arm)]  # eq. (5)'s rotor order
    for i, (x, y) in enumerate(expected_xy):
        actuator = model.actuator(robot.actuators[i])
        assert actuator.trntype[0] == mujoco.mjtTrn.mjTRN_SITE
        site = actuator.trnid[0]
        assert model.site_bodyid[site] == body.id
        # MuJoCo re-expresses sites in the body's inertial frame: a few roundings of the arm
        np.testing.assert_allclose(model.site_pos[site], (x, y, 0.0), rtol=0, atol=sum_rounding(arm, terms=4))
        sign = (-1) ** (i + 1)  # -c, +c, -c, +c
        np.testing.assert_array_equal(actuator.gear, (0, 0, 1, 0, 0, sign * yaw if yaw else 0.0))
        np.testing.assert_array_equal(actuator.ctrlrange, (0.0, max_thrust))
    if name == "ionocraft":
        assert np.all(model.actuator_gear[:, 5] == 0.0)  # exactly zero yaw gear, not merely small


@pytest.mark.parametrize("name", sorted(SPEC))
def test_every_element_named_and_scene_parts(name: str) -> None:
    model = load_robot(name).model()
    for prefix, obj in _NAMED.items():
        count = getattr(model, f"n{prefix}")
        start = 1 if prefix == "body" else 0  # the world body is MuJoCo's
        for i in range(start, count):
            assert mujoco.mj_id2name(model, obj, i), f"unnamed {obj.name} {i} in {name}"
    cameras = [model.camera(i) for i in range(model.ncam)]
    modes = {int(cam.mode[0]) for cam in cameras}
    assert len(cameras) >= 2
    assert mujoco.mjtCamLight.mjCAMLIGHT_FIXED in modes and mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM in modes
    sensors = {model.sensor(i).name: model.sensor(i) for i in range(model.nsensor)}
    imu = model.site("imu").id
    for sensor_name, kind in (
        ("gyro", mujoco.mjtSensor.mjSENS_GYRO),
        ("accelerometer", mujoco.mjtSensor.mjSENS_ACCELEROMETER),
        ("orientation", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
    ):
        assert sensors[sensor_name].type[0] == kind and sensors[sensor_name].objid[0] == imu
    assert model.vis.quality.shadowsize == 0 and model.vis.quality.offsamples == 0
    assert model.key("hover").id == 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "sky") >= 0


def test_load_by_name_or_path_is_the_same_robot() -> None:
    by_name = load_robot("crazyflie")
    by_path = load_robot(MODELS_XML / "crazyflie.xml")
    assert by_path.xml_path == by_name.xml_path
    np.testing.assert_array_equal(by_path.mixer, by_name.mixer)


def test_unknown_robot_name_suggests() -> None:
    with pytest.raises(UnknownNameError, match="crazyflie"):
        load_robot("crazyfly")
    with pytest.raises(RobotSpecError, match="does not exist"):
        load_robot("no/such/robot.xml")


def test_a_new_robot_is_a_new_xml_file(tmp_path) -> None:
    robot = load_robot(scaled_quad.write_quad(tmp_path))
    g = 9.81
    assert robot.name == "bigquad"
    assert robot.mass == scaled_quad.MASS
    np.testing.assert_allclose(robot.hover_thrust, scaled_quad.MASS * g / 4, rtol=1e-12)
    assert robot.n_substeps == round(scaled_quad.CONTROL_DT / scaled_quad.PHYSICS_DT)
    assert robot.has_yaw_authority
    # A parameter the file leaves out is mjlearn's default scaled to the robot: its size is the rotors'
    # reach from the centre (ARM sqrt 2), against the 5 cm robot the defaults are for.
    assert robot.size == pytest.approx(scaled_quad.ARM * np.sqrt(2))
    assert robot.param("hover_height") == pytest.approx(1.0 * robot.size / 0.05)
    assert robot.param("init_angle_noise") == 0.05  # angles do not scale
    assert robot.param("exploration_sigma") == pytest.approx(0.01 * scaled_quad.MASS / 0.027)
    assert robot.notes == ()  # nothing needed completing


@pytest.mark.parametrize(
    ("breakage", "note"),
    [
        ({"imu_site": "sensor_site"}, "IMU site 'sensor_site' (it carries the gyro) renamed 'imu'"),
        ({"gyro": False}, "added a gyro sensor 'gyro' on the IMU site"),
    ],
)
def test_a_file_lacking_imu_parts_is_completed_and_says_so(tmp_path, breakage: dict, note: str) -> None:
    robot = load_robot(scaled_quad.write_quad(tmp_path, **breakage))
    assert note in robot.notes
    model = robot.model()
    for name in ("gyro", "accelerometer", "orientation"):
        sensor = model.sensor(name)
        assert model.site(int(sensor.objid[0])).name == "imu"


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        ({"joint": ""}, "free joint"),
        ({"joint": '<joint name="slide" type="slide"/>'}, "free joint"),
        ({"n_rotors": 3}, "or on its edge"),
        ({"control_dt": 0.005}, "whole number of physics steps"),
        ({"control_dt": 0.001}, "whole number of physics steps"),
    ],
)
def test_malformed_mjcf_names_what_is_missing(tmp_path, breakage: dict, message: str) -> None:
    path = scaled_quad.write_quad(tmp_path, **breakage)
    with pytest.raises(RobotSpecError, match=message):
        load_robot(path)


def test_mjcf_that_does_not_compile(tmp_path) -> None:
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(RobotSpecError, match="does not compile"):
        load_robot(path)


A = scaled_quad.ARM


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        ({"timestep": 0}, r"<option timestep> must be a number of seconds > 0"),
        ({"gravity": "0 0 9.81"}, r"<option gravity> must point down"),
        ({"gravity": "3 0 -9.81"}, r"<option gravity> must point down"),
        ({"gravity": "0 0 0"}, r"<option gravity> must point down"),
        ({"hover_height": "nan"}, r"<custom><numeric name='hover_height'> must be finite"),
        ({"hover_height": "inf"}, r"<custom><numeric name='hover_height'> must be finite"),
        ({"max_thrust": 0.001}, r"not enough to lift the robot's weight"),
        ({"max_thrust": 0.5}, r"not enough to lift the robot's weight"),  # 2 N at full range, 4.9 N weight
        ({"rotor_xy": ((0, 0),) * 4}, r"cannot command thrust, roll and pitch independently"),
        (
            {"rotor_xy": ((-A, 0), (-A, 0), (A, 0), (A, 0))},
            r"cannot command thrust, roll and pitch independently",
        ),
    ],
)
def test_mjcf_sanity_each_case_one_clear_error(tmp_path, monkeypatch, breakage: dict, message: str) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its NaN warning to MUJOCO_LOG.TXT in the working folder
    with pytest.raises(RobotSpecError, match=message):
        load_robot(scaled_quad.write_quad(tmp_path, **breakage))


@pytest.mark.parametrize(
    ("yaw_gears", "authority", "reason"),
    [
        ((-0.016, 0.016, -0.016, 0.016), True, ""),
        ((0.0,) * 4, False, "no yaw torque"),
        ((-A, A, A, -A), False, "yaw not independent of roll"),  # the yaw column is the roll column
        ((A, A, -A, -A), False, "yaw not independent of pitch"),  # ... or the pitch column
        ((0.02,) * 4, False, "yaw not independent of thrust"),  # yaw comes with thrust
    ],
)
def test_yaw_counts_only_when_independent_of_thrust_roll_and_pitch(tmp_path, yaw_gears, authority, reason):
    robot = load_robot(scaled_quad.write_quad(tmp_path, yaw_gears=yaw_gears))
    assert robot.has_yaw_authority is authority
    assert robot.yaw_authority_reason == reason
    from mjlearn.cli.robots import describe
    from mjlearn.controllers.pid import PIDController
    from mjlearn.suite.objectives import hover_weights

    expected = "yaw authority: yes" if authority else f"yaw authority: no ({reason})"
    assert describe(robot)[0].endswith(expected)
    assert ("yaw" in PIDController(robot).gains) is authority  # the PID leaves an unactuated yaw alone
    assert (hover_weights(robot).yaw_rate > 0) is authority  # and so does the hover objective


def test_digest_follows_the_compiled_model_not_the_text(tmp_path) -> None:
    for folder in "abc":
        (tmp_path / folder).mkdir()
    base = load_robot(scaled_quad.write_quad(tmp_path / "a"))
    text = scaled_quad.quad_xml()
    reformatted = tmp_path / "b" / "bigquad.xml"
    reformatted.write_text("<!-- the same robot, written differently -->\n" + text.replace("  ", "\t"))
    heavier = scaled_quad.write_quad(tmp_path / "c")
    heavier.write_text(text.replace(f'mass="{scaled_quad.MASS}"', f'mass="{scaled_quad.MASS * 1.01}"'))
    assert load_robot(reformatted).digest == base.digest
    assert load_robot(heavier).digest != base.digest
    assert base.digest != load_robot("crazyflie").digest


def test_each_model_is_a_private_copy_that_flies_as_a_fresh_compilation() -> None:
    robot = load_robot("crazyflie")
    edited, untouched = robot.model(), robot.model()
    edited.opt.timestep *= 2.0
    edited.body_mass[:] = 0.0
    assert untouched.opt.timestep == robot.physics_dt and robot.model().body_mass.sum() > 0.0
    fresh = robot.completion.spec.compile()  # what every call compiled before: the same flight, bit for bit
    flights = []
    for model in (fresh, robot.model()):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        data.ctrl[:] = robot.hover_thrust * np.array([1.02, 0.99, 1.01, 0.98])
        for _ in range(500):
            mujoco.mj_step(model, data)
        flights.append(np.concatenate([data.qpos, data.qvel, data.sensordata]))
    np.testing.assert_array_equal(flights[0], flights[1])
    assert np.linalg.norm(flights[0][:3] - fresh.key_qpos[0][:3]) > 1e-4  # it flew somewhere
    with pytest.raises(ValueError):
        robot.command_scale[0] = 2.0  # computed once, shared: read-only


def test_clip_is_np_clip_to_the_actuator_range_nan_included() -> None:
    robot = load_robot("crazyflie")
    rng = np.random.default_rng(0)
    thrust = rng.uniform(-0.1, 2.0 * robot.ctrl_high.max(), (50, 4))
    thrust[3, 1], thrust[7] = np.nan, (np.inf, -np.inf, 0.0, -0.0)
    np.testing.assert_array_equal(robot.clip(thrust), np.clip(thrust, robot.ctrl_low, robot.ctrl_high))
    np.testing.assert_array_equal(robot.clip(thrust[5]), np.clip(thrust[5], robot.ctrl_low, robot.ctrl_high))
