"""MuJoCo Menagerie's quadrotors as they are: Skydio X2 (four rotors, yaw gears that follow roll) and
Bitcraze cf2 (one site driven by a body thrust and three moments), completed through MjSpec, physics
unchanged, hovered by the PID and flown by the full stack. The files in tests/menagerie are Menagerie's
with their mesh geoms removed (see each file's header)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from rounding import sum_rounding

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.pid import PIDController
from mjlearn.errors import RobotSpecError
from mjlearn.robots import load_robot
from mjlearn.robots.settings import robot_settings
from mjlearn.sim.loop import run_episode
from mjlearn.sim.render import render_frame

MENAGERIE = Path(__file__).parent / "menagerie"
X2, CF2, CF2_FIRST = (MENAGERIE / name for name in ("x2.xml", "cf2.xml", "cf2_first_release.xml"))
G = 9.81


def test_x2_is_derived_from_its_own_file_and_has_no_yaw_authority():
    robot = load_robot(X2)
    assert robot.mass == pytest.approx(1.325)
    np.testing.assert_allclose(robot.hover_thrust, 3.2495625, rtol=1e-9)  # Menagerie's hover keyframe
    assert robot.physics_dt == 0.01 and robot.control_dt == 0.02
    # Yaw gears -+ + - on rotors at y = -+ + -: the yaw row is 0.0201 / 0.18 of the roll row.
    np.testing.assert_allclose(robot.mixer[1], robot.mixer[3] * 0.0201 / 0.18, rtol=1e-9)
    assert robot.yaw_authority_reason == "yaw not independent of roll" and not robot.has_yaw_authority
    assert "yaw" not in PIDController(robot).gains  # no yaw loop fighting the roll loop
    # Its size: the radius of a disc with its mass and yaw inertia (the rotor ellipsoids make it more
    # than the rotors' 0.23 m reach).
    assert robot.size == pytest.approx(np.sqrt(2 * robot.inertia.max() / robot.mass))
    assert robot.size > np.hypot(0.14, 0.18)
    scale = robot.size / 0.05
    assert robot.param("hover_height") == pytest.approx(scale)  # not the Crazyflie's 1 m
    assert robot.param("length_scale") == pytest.approx(robot.size)
    np.testing.assert_allclose(robot.params["flight_box"], 2.0 * scale)
    assert robot.param("exploration_sigma") == pytest.approx(0.01 * 1.325 / 0.027)
    np.testing.assert_allclose(robot.command_scale, 1.0)
    assert robot.notes == (
        "gyro sensor 'body_gyro' on the IMU site read as 'gyro'",
        "accelerometer sensor 'body_linacc' on the IMU site read as 'accelerometer'",
        "framequat sensor 'body_quat' on the IMU site read as 'orientation'",
    )


@pytest.mark.parametrize("path", [CF2, CF2_FIRST], ids=["cf2", "cf2_first_release"])
def test_cf2s_thrust_and_moments_make_a_full_rank_mixer(path):
    robot = load_robot(path)
    assert robot.actuators == ("body_thrust", "x_moment", "y_moment", "z_moment")
    moment = 1e-5 / float(robot.ctrl_high[1])  # N m per unit command: gear 1e-5 (cf2) or 1 (first release)
    expected = np.zeros((4, 4))
    expected[0, 0], expected[3, 1], expected[2, 2], expected[1, 3] = 1.0, -moment, -moment, -moment
    np.testing.assert_allclose(robot.mixer, expected, rtol=1e-12)
    # solved through the mixer: n eps cond(mixer) of the thrust (its moments are 1e-5 of its thrust)
    atol = sum_rounding(np.linalg.cond(robot.mixer) * 0.027 * G, terms=4)
    np.testing.assert_allclose(robot.hover_thrust, [0.027 * G, 0, 0, 0], rtol=0, atol=atol)
    assert robot.has_yaw_authority
    np.testing.assert_allclose(robot.command_scale, [1.0, *(3 * [robot.size / moment])])


def test_a_file_without_imu_or_camera_is_completed_and_says_so():
    robot = load_robot(CF2_FIRST)
    assert robot.notes == (
        "added an IMU site 'imu' at the origin of body 'cf2'",
        "added a gyro sensor 'gyro' on the IMU site",
        "added an accelerometer sensor 'accelerometer' on the IMU site",
        "added a framequat sensor 'orientation' on the IMU site",
        "added a camera 'track' following body 'cf2'",
    )
    model = robot.model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert render_frame(model, data, "track", 80, 60).shape == (60, 80, 3)


@pytest.mark.parametrize("path", [X2, CF2, CF2_FIRST], ids=["x2", "cf2", "cf2_first_release"])
def test_completion_leaves_the_physics_and_the_sensor_readings_unchanged(path):
    robot = load_robot(path)
    original, completed = mujoco.MjModel.from_xml_path(str(path)), robot.model()
    rng = np.random.default_rng(0)
    controls = rng.uniform(robot.ctrl_low, robot.ctrl_high, (200, 4))
    runs = []
    for model in (original, completed):
        data = mujoco.MjData(model)
        data.qpos[2], data.qvel[3:6] = 1.0, (0.3, -0.2, 0.5)
        trajectory = []
        for u in controls:
            data.ctrl[:] = u
            mujoco.mj_step(model, data)
            trajectory.append(np.concatenate([data.qpos, data.qvel, data.sensordata[: original.nsensordata]]))
        runs.append(np.array(trajectory))
    np.testing.assert_array_equal(runs[0], runs[1])  # bit for bit, sensors included where the file has them


@pytest.mark.parametrize("path", [X2, CF2, CF2_FIRST], ids=["x2", "cf2", "cf2_first_release"])
def test_the_pid_hovers_menagerie_robots_for_5_seconds(path):
    robot = load_robot(path)
    env = suite.load(str(path), "hover", task_kwargs={"random": 0}, environment_kwargs={"time_limit": 5.0})
    states = []

    class Watch:
        def on_episode_start(self, env, observation):
            states.append(observation["state"])

        def after_control_step(self, transition):
            states.append(transition.next_observation["state"])

        def on_episode_end(self, record):
            pass

    record = run_episode(env, PIDController(robot), [Watch()])
    assert record.end_reason == "time_limit" and record.seconds == pytest.approx(5.0)
    states = np.array(states)
    height = robot.param("hover_height")
    assert np.abs(states[len(states) // 2 :, 2] - height).max() < robot.param("hover_bound")
    assert np.abs(states[:, 6:8]).max() < 0.1  # roll and pitch held within 6 degrees


def test_mjlearn_run_flies_the_x2_on_least_squares(tmp_path, capsys):
    out = tmp_path / "x2"
    code = main(["run", "--robot", str(X2), "--model", "lstsq", "--seconds", "3", "--out", str(out)])
    summary = capsys.readouterr().out
    assert code == 0, summary
    planner = robot_settings(load_robot(X2))["mpc_planner"]  # derived: no file name picks it
    assert summary.startswith(f"SUCCESS: x2 hover with {planner} MPC on lstsq")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["seconds_aloft"] == pytest.approx(3.0)
    assert json.loads((out / "config.json").read_text())["robot"] == str(X2)
    assert (out / "flight.mp4").stat().st_size > 0


def broken(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text
    path = tmp_path / source.name
    text = re.sub(
        r"<keyframe>.*</keyframe>", "", text.replace(old, new), flags=re.S
    )  # sized for the original
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("source", "old", "new", "message"),
    [
        (X2, "<freejoint/>", "", "free joint"),
        # three rotors: the one left beside the others idles at hover, with no authority to spare
        (X2, '<motor class="x2" name="thrust4" site="thrust4" gear="0 0 1 0 0 -.0201"/>', "", "on its edge"),
        # every rotor on the centre line: thrust, and nothing to roll or pitch with
        (
            X2,
            'pos="-.14 -.18 .05"/>\n      <site name="thrust2" pos="-.14 .18 .05"/>\n      <site name="thrust3" pos=".14 .18 .08"/>\n      <site name="thrust4" pos=".14 -.18 .08"/>',
            'pos="0 0 .05"/>\n      <site name="thrust2" pos="0 0 .05"/>\n      <site name="thrust3" pos="0 0 .08"/>\n      <site name="thrust4" pos="0 0 .08"/>',
            "no roll torque; no pitch torque",
        ),
        # cf2 with its x moment turned into a second y moment: roll cannot be commanded
        (CF2, 'gear="0 0 0 -0.00001 0 0"', 'gear="0 0 0 0 -0.00001 0"', "no roll torque"),
    ],
    ids=["no-free-joint", "three-rotors", "rotors-on-the-axis", "no-roll-moment"],
)
def test_a_menagerie_like_file_that_cannot_fly_is_refused_naming_what_is_missing(
    tmp_path, capsys, source, old, new, message
):
    path = broken(tmp_path, source, old, new)
    with pytest.raises(RobotSpecError, match=message):
        load_robot(path)
    assert main(["robots", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.split(";")[0] in err


def test_mjlearn_robots_reports_the_derivation_and_the_completion(capsys):
    assert main(["robots", str(X2), str(CF2_FIRST)]) == 0
    out = capsys.readouterr().out
    assert "x2: mass 1325 g, hover thrust 3249.56 mN per actuator" in out
    assert "yaw authority: no (yaw not independent of roll)" in out
    assert "hover command body_thrust 0.26487 (0..0.35), x_moment 0 (-1e-05..1e-05)" in out
    assert "completed: added an IMU site 'imu' at the origin of body 'cf2'" in out
    assert "hover_height" in out and "scaled to its size (30.3 cm)" in out
    # realism a file leaves out is off, not scaled: one line says so, no list of zeros
    assert "realism: none (ideal" in out and "gyro_noise" not in out and "control_latency" not in out
