"""Headless rendering: the robots are visible from every camera, videos have the frames their
simulated time asks for, files appear atomically, and a user's MUJOCO_GL is respected."""

from __future__ import annotations

import os
import subprocess
import sys

import mediapy
import mujoco
import numpy as np
import pytest
from processes import DEADLINE_S

from mjlearn import suite
from mjlearn.controllers.pid import PIDController
from mjlearn.errors import ConfigError
from mjlearn.robots import load_robot
from mjlearn.sim.gl import RenderBackendError, require_backend
from mjlearn.sim.loop import run_episode
from mjlearn.sim.render import VideoConfig, VideoRecorder, render_frame, write_still, write_video


def _hover_data(name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = load_robot(name).model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("camera", ["overview", "track"])
@pytest.mark.parametrize("name", ["crazyflie", "ionocraft"])
def test_robot_is_visible_with_front_and_back_colours(name: str, camera: str, tmp_path) -> None:
    model, data = _hover_data(name)
    frame = render_frame(model, data, camera, 320, 240)
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    body = model.body(load_robot(name).body).id
    model.geom_rgba[model.geom_bodyid == body, 3] = 0.0  # the same view without the robot
    empty = render_frame(model, data, camera, 320, 240)
    changed = np.any(frame != empty, axis=-1)
    assert changed.mean() > 0.003, "robot covers too little of the image"
    rows, cols = np.nonzero(changed)
    assert 40 < rows.mean() < 200 and 60 < cols.mean() < 260, "robot is not framed near the centre"
    robot_pixels = frame[changed].astype(int)
    red = (robot_pixels[:, 0] > 150) & (robot_pixels[:, 2] < 100)
    blue = (robot_pixels[:, 2] > 150) & (robot_pixels[:, 0] < 100)
    assert red.sum() > 20 and blue.sum() > 20, "front (red) and back (blue) must both show"
    still = write_still(tmp_path / "still.png", load_robot(name), camera, 320, 240)
    assert still.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(mediapy.read_image(still), frame)  # the same view, losslessly
    assert sorted(os.listdir(tmp_path)) == ["still.png"]


def _film(name: str, config: VideoConfig, seconds: float, target_rise: float = 0.0) -> VideoRecorder:
    env = suite.load(name, "hover", task_kwargs={"random": 0})
    target = env.task.target + (0.0, 0.0, target_rise)
    video = VideoRecorder(config)
    record = run_episode(env, PIDController(env.task.robot, target=target), [video], seconds=seconds)
    assert record.end_reason == "time_limit"
    return video


def test_video_has_one_frame_per_period_and_decodes(tmp_path) -> None:
    config = VideoConfig(camera="overview", fps=25.0, width=160, height=128)
    video = _film("crazyflie", config, seconds=1.0, target_rise=0.3)
    assert len(video.frames) == 26  # t = 0, 0.04, ..., 1.0
    path = video.write(tmp_path / "climb.mp4")
    assert sorted(os.listdir(tmp_path)) == ["climb.mp4"]  # no temporary left beside it
    decoded = mediapy.read_video(str(path))
    assert decoded.shape == (26, 128, 160, 3)
    assert decoded.metadata.fps == pytest.approx(25.0)
    assert np.abs(decoded[0].astype(int) - decoded[-1].astype(int)).mean() > 0.5  # the robot climbed


def test_video_faster_than_control_rate_renders_physics_steps() -> None:
    """Crazyflie control is 50 Hz; at 100 fps every frame is a distinct physics instant."""
    video = _film("crazyflie", VideoConfig(camera="overview", fps=100.0, width=64, height=48), 0.2, 0.3)
    assert len(video.frames) == 21
    assert video.wants_physics_steps
    distinct = {frame.tobytes() for frame in video.frames}
    assert len(distinct) > 15


def test_write_video_is_atomic_and_checks_input(tmp_path) -> None:
    frames = np.zeros((3, 16, 16, 3), np.uint8)
    with pytest.raises(ConfigError, match="no frames"):
        write_video(tmp_path / "empty.mp4", [], 30)
    with pytest.raises(ConfigError, match=".mp4"):
        write_video(tmp_path / "clip.avi", frames, 30)
    with pytest.raises(ConfigError, match="fps"):
        write_video(tmp_path / "clip.mp4", frames, 0)
    with pytest.raises(Exception):  # noqa: B017 (mediapy's own error for a frame of the wrong rank)
        write_video(tmp_path / "bad.mp4", np.zeros((3, 16), np.uint8), 30)
    assert os.listdir(tmp_path) == []


def test_unknown_camera_and_oversized_frames_are_clear_errors() -> None:
    model, data = _hover_data("crazyflie")
    with pytest.raises(ConfigError, match="overview, track"):
        render_frame(model, data, "side")
    with pytest.raises(ConfigError, match="offscreen buffer"):
        render_frame(model, data, "track", 4000, 240)


def test_missing_backend_names_egl_and_osmesa(monkeypatch) -> None:
    monkeypatch.delenv("MUJOCO_GL")
    with pytest.raises(RenderBackendError, match="EGL.*OSMesa"):
        require_backend()


_PROBE = (
    "import os, mjlearn, mujoco; from mjlearn.sim.render import render_frame; "
    "from mjlearn.robots import load_robot; m = load_robot('ionocraft').model(); d = mujoco.MjData(m); "
    "mujoco.mj_forward(m, d); f = render_frame(m, d, 'track', 32, 24); "
    "print(mjlearn.GL_BACKEND, os.environ['MUJOCO_GL'], f.shape, f.max() > 0)"
)


@pytest.mark.parametrize("backend", ["osmesa", "egl"])
def test_user_mujoco_gl_is_respected(backend: str) -> None:
    other = {"egl": "osmesa", "osmesa": "egl"}[backend]  # a stale PYOPENGL_PLATFORM from a parent
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": other}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=DEADLINE_S
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[:2] == [backend, backend]
    assert "(24, 32, 3) True" in out.stdout


def test_backend_is_chosen_when_the_user_sets_none() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=DEADLINE_S
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] in ("egl", "osmesa")


def test_importing_mujoco_first_is_a_clear_error() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    probe = "import mujoco; " + _PROBE
    out = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=DEADLINE_S
    )
    assert out.returncode != 0
    assert "RenderBackendError: mujoco was imported before mjlearn" in out.stderr


@pytest.mark.slow
def test_render_benchmarks_report_their_figures() -> None:
    from mjlearn.bench.render import encode_fps, render_fps, rollout_throughput

    rendered = render_fps(quick=True)
    assert rendered["crazyflie"]["fps"] > 0 and rendered["ionocraft"]["cpu_fps"] > 0
    assert encode_fps(quick=True)["fps"] > 0
    throughput = rollout_throughput(quick=True)["ionocraft"]
    assert throughput["physics_steps_per_s"] == pytest.approx(10 * throughput["control_steps_per_s"])
