"""Every number an MJCF gives a robot is finite and in range, or the robot is refused in one line naming
the field (RobotSpecError, exit 2), in every verb that loads one; and a MUJOCO_GL that mujoco would
refuse stops only rendering."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from processes import DEADLINE_S, mjlearn_argv

from mjlearn.cli import main
from mjlearn.errors import RobotSpecError
from mjlearn.gym.env import FlyerEnv
from mjlearn.robots import MODELS_XML, load_robot
from mjlearn.sim import gl

GOOD = (MODELS_XML / "crazyflie.xml").read_text()
CTRLRANGE, GEAR = 'ctrlrange="0 0.149"', 'gear="0 0 1 0 0 -0.0251"'
INERTIAL = 'mass="0.027" diaginertia="1.4e-5 1.4e-5 2.17e-5"'

# (what is replaced, by what, the gist of the one-line refusal)
BAD_NUMBERS = {
    "nan_ctrlrange": (CTRLRANGE, 'ctrlrange="0 nan"', "actuator 'thrust_1' ctrlrange [0.0, nan] holds NaN"),
    "inf_ctrlrange": (CTRLRANGE, 'ctrlrange="0 inf"', "actuator 'thrust_1' ctrlrange [0.0, inf] is infinite"),
    "huge_ctrlrange": (CTRLRANGE, 'ctrlrange="0 1e300"', "ctrlrange [0.0, 1e+300] exceeds 1e+10"),
    "nan_gear": (GEAR, 'gear="0 0 nan 0 0 -0.0251"', "actuator 'thrust_1' gear [0.0, 0.0, nan"),
    "nan_yaw_gear": (GEAR, 'gear="0 0 1 0 0 nan"', "actuator 'thrust_1' gear [0.0, 0.0, 1.0, 0.0, 0.0, nan]"),
    "huge_gear": (GEAR, 'gear="0 0 1e300 0 0 -0.0251"', "gear [0.0, 0.0, 1e+300, 0.0, 0.0, -0.0251] exceeds"),
    "huge_wrench": (  # gear and ctrlrange each in bounds, their product not
        f'{GEAR} ctrllimited="true" {CTRLRANGE}',
        'gear="0 0 1e6 0 0 -0.0251" ctrllimited="true" ctrlrange="0 1e6"',
        "actuator 'thrust_1' at the end of its ctrlrange gives a force or torque of 1e+12",
    ),
    "inf_mass": (INERTIAL, 'mass="inf" diaginertia="1.4e-5 1.4e-5 2.17e-5"', "body 'crazyflie' mass [inf]"),
    "huge_inertia": (INERTIAL, 'mass="0.027" diaginertia="1e300 1e300 1e300"', "body 'crazyflie' inertia"),
    "nan_site": ('name="rotor_1" pos="-0.028', 'name="rotor_1" pos="nan', "site 'rotor_1' pos [nan"),
    "tiny_timestep": ('timestep="0.002"', 'timestep="1e-300"', "at most 10000 are allowed"),
    "nan_gravity": (
        'timestep="0.002"',
        'timestep="0.002" gravity="0 0 nan"',
        "<option gravity> [0.0, 0.0, nan]",
    ),
    "negative_hover_height": (
        '"hover_height" data="1.0"',
        '"hover_height" data="-5"',
        "'hover_height'> must be > 0",
    ),
    "huge_episode": (
        '"episode_seconds" data="10.0"',
        '"episode_seconds" data="1e300"',
        "at most 10000000 control",
    ),
    "tilt_past_pi": ('data="0.7853981633974483"', 'data="4"', "'tilt_limit'> must be at most pi"),
}


def _write(folder: Path, name: str, old: str, new: str) -> Path:
    assert old in GOOD, name
    (folder / "common").mkdir(exist_ok=True)
    (folder / "common" / "scene.xml").write_text((MODELS_XML / "common" / "scene.xml").read_text())
    path = folder / f"{name}.xml"
    path.write_text(GOOD.replace(old, new, 1))
    return path


@pytest.mark.parametrize("name", sorted(BAD_NUMBERS))
def test_a_bad_number_is_refused_naming_its_field(tmp_path, name):
    old, new, gist = BAD_NUMBERS[name]
    with pytest.raises(RobotSpecError, match=f"^{name}.xml: .*") as refused:
        load_robot(_write(tmp_path, name, old, new))
    assert gist in str(refused.value)


@pytest.fixture(scope="module")
def nan_ctrlrange(tmp_path_factory) -> Path:
    old, new, _ = BAD_NUMBERS["nan_ctrlrange"]
    return _write(tmp_path_factory.mktemp("mjcf"), "nan_ctrlrange", old, new)


@pytest.mark.parametrize(
    "verb",
    [
        ["robots", "{path}"],
        ["rollout", "--robot", "{path}", "--seconds", "0.1"],
        ["collect", "--robot", "{path}", "--episodes", "1", "--steps", "5", "--out", "{out}/d.npz"],
        ["study", "--vary", "robot=crazyflie,{path}", "--out", "{out}/study"],
    ],
    ids=lambda verb: verb[0],
)
def test_every_verb_that_loads_the_robot_refuses_a_nan_in_one_line(capfd, tmp_path, nan_ctrlrange, verb):
    argv = [arg.format(path=nan_ctrlrange, out=tmp_path) for arg in verb]
    assert main(argv) == 2
    out, err = capfd.readouterr()  # file descriptors: MuJoCo's own C warnings would show here
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "ctrlrange [0.0, nan] holds NaN" in lines[0], err
    assert not any(tmp_path.iterdir())  # refused before any work


def test_the_gym_env_refuses_a_nan_like_the_cli(nan_ctrlrange):
    with pytest.raises(RobotSpecError, match=r"ctrlrange \[0.0, nan\] holds NaN"):
        FlyerEnv(robot=str(nan_ctrlrange), task="hover")


def test_an_unusable_mujoco_gl_disables_rendering_only(monkeypatch):
    monkeypatch.delenv(gl._INVALID, raising=False)  # restored after, like MUJOCO_GL
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    assert gl.select_backend() is None
    assert os.environ["MUJOCO_GL"] == "disable"  # what mujoco and dm_control import with
    with pytest.raises(
        gl.RenderBackendError, match=r"MUJOCO_GL='bogus' is not an OpenGL backend.*egl, osmesa, glfw"
    ):
        gl.require_backend()
    monkeypatch.setenv("MUJOCO_GL", "OSMesa")  # a good one, in mujoco's spelling: lower-cased
    assert gl.select_backend() == "osmesa" and gl._INVALID not in os.environ


def _bogus_gl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.run(
        mjlearn_argv(*args), env=env, cwd=cwd, capture_output=True, text=True, timeout=DEADLINE_S
    )


def test_with_mujoco_gl_bogus_verbs_that_render_nothing_work_and_video_is_refused_first(tmp_path):
    listed = _bogus_gl("robots", cwd=tmp_path)
    assert listed.returncode == 0 and listed.stderr == "", listed.stderr
    assert "crazyflie: mass 27 g" in listed.stdout
    video = tmp_path / "flight.mp4"
    refused = _bogus_gl(
        "rollout", "--robot", "crazyflie", "--seconds", "0.1", "--video", str(video), cwd=tmp_path
    )
    assert refused.returncode == 4, refused.stderr
    (line,) = refused.stderr.strip().splitlines()
    assert "MUJOCO_GL='bogus' is not an OpenGL backend: set it to one of egl, osmesa, glfw" in line
    assert "ended by" not in refused.stdout and not video.exists()  # refused before the flight


def test_mujoco_gl_bogus_does_not_break_importing_mujoco_after_mjlearn(tmp_path):
    probe = "import mjlearn, mujoco, dm_control.mujoco; print(mujoco.MjModel.from_xml_string('<mujoco/>').nq)"
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    done = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=DEADLINE_S
    )
    assert done.returncode == 0 and done.stdout.strip() == "0", done.stderr
