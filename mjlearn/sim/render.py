"""Headless rendering: still frames, a video-recording rollout callback and atomic mp4 export.

The GL backend (MUJOCO_GL) is settled in `mjlearn.sim.gl` when mjlearn is imported, before mujoco; here
a renderer that cannot start becomes a `RenderBackendError` naming both EGL and OSMesa.
A tracking task's reference path is drawn into every frame (user geoms added to the scene).
Video frames are taken on simulation time, frame k at t = k / fps after the episode start: at the
first control step at or after that time, or at physics steps when fps exceeds the control rate.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mediapy
import mujoco
import numpy as np

from mjlearn.core.fileio import atomic_path, check_output_file
from mjlearn.errors import ConfigError, EnvironmentIOError, check_positive
from mjlearn.robots import Robot
from mjlearn.sim.gl import RenderBackendError, require_backend
from mjlearn.sim.loop import BaseCallback, Transition

PATH_SEGMENTS = 200  # a tracking task's reference drawn in the scene as this many capsules
PATH_WIDTH = 0.05  # their radius, in robot lengths (length_scale)
PATH_RGBA = np.array([1.0, 0.55, 0.0, 0.8], dtype=np.float32)
_TIME_TOLERANCE = 1e-9  # seconds: physics time accumulates rounding error over many steps
# x264 "superfast" at mediapy's default quality (qp 20): ~3x the frames/s of the default "medium"
# preset for about the same file size on these flat-shaded scenes.
_H264_ARGS = {"qp": 20, "ffmpeg_args": ["-preset", "superfast"]}


@dataclass(frozen=True)
class VideoConfig:
    """What a video looks like."""

    camera: str = "track"  # camera name in the robot's MJCF
    fps: float = 30.0  # frames per second of simulation time (and of the mp4)
    width: int = 320  # pixels
    height: int = 240  # pixels

    def __post_init__(self) -> None:
        check_positive("fps", self.fps)
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"video {name} must be a whole number of pixels >= 1, got {value!r}")


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A mujoco.Renderer, with size and backend failures turned into clear errors."""
    backend = require_backend()
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise ConfigError(f"image size must be positive integers, got {width}x{height}")
    limit = (model.vis.global_.offwidth, model.vis.global_.offheight)
    if width > limit[0] or height > limit[1]:
        raise ConfigError(
            f"image size {width}x{height} exceeds the model's offscreen buffer {limit[0]}x{limit[1]} "
            "(<visual><global offwidth offheight>)"
        )
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as error:  # mujoco raises assorted errors when a GL context cannot be made
        raise RenderBackendError(
            f"could not start OpenGL with MUJOCO_GL={backend!r} ({error}); headless rendering needs EGL "
            "(libegl1 + libegl-mesa0) or OSMesa (libosmesa6): install one and set MUJOCO_GL=egl or osmesa"
        ) from None


def camera_id(model: mujoco.MjModel, camera: str) -> int:
    """The id of a named camera, or a ConfigError listing the cameras the model has."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if index < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ConfigError(f"no camera {camera!r} in the model: expected one of {', '.join(names)}")
    return index


def render_frame(
    model: mujoco.MjModel, data: mujoco.MjData, camera: str = "track", width: int = 320, height: int = 240
) -> np.ndarray:
    """One (height, width, 3) uint8 image of `data` seen from `camera`."""
    cam = camera_id(model, camera)
    with make_renderer(model, width, height) as renderer:
        renderer.update_scene(data, camera=cam)
        return renderer.render()


def require_ffmpeg(without: str = "pass --no-video") -> None:
    """Raise EnvironmentIOError, saying how to get one (or do `without`), unless mediapy finds ffmpeg."""
    if not mediapy.video_is_available():
        raise EnvironmentIOError(
            f"video needs ffmpeg, which is not on PATH: install it (apt install ffmpeg) or {without}"
        )


def check_video_path(path: str | os.PathLike[str]) -> Path:
    """An mp4 output path that may be written (ConfigError, OutputPathError or EnvironmentIOError)."""
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ConfigError(f"video path must end in .mp4, got {str(path)!r}")
    return check_output_file(path)


def check_video(model: mujoco.MjModel, config: VideoConfig, without: str = "pass --no-video") -> None:
    """Everything filming `model` needs, checked before any work: the camera, the image size, a GL
    context that starts, and ffmpeg. Raises ConfigError or EnvironmentIOError (RenderBackendError)."""
    camera_id(model, config.camera)
    make_renderer(model, config.width, config.height).close()
    require_ffmpeg(without)


def write_video(path: str | os.PathLike[str], frames: Sequence[np.ndarray] | np.ndarray, fps: float) -> Path:
    """Write frames as an h264 mp4, atomically: the file appears under `path` only when complete.

    Raises EnvironmentIOError when ffmpeg is missing or fails (the target is then untouched).
    """
    path = check_video_path(path)
    check_positive("fps", fps)
    if len(frames) == 0:
        raise ConfigError("no frames to write: the episode recorded no video frames")
    require_ffmpeg()
    with atomic_path(path) as tmp:
        try:
            mediapy.write_video(tmp, frames, fps=fps, codec="h264", **_H264_ARGS)
        except (RuntimeError, OSError) as error:  # ffmpeg exited early, crashed or was killed
            detail = " ".join(str(error).replace(str(tmp), path.name).split())[:300]
            raise EnvironmentIOError(f"ffmpeg could not write {str(path)!r}: {detail}") from error
    return path


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> Path:
    """Write an image (PNG by suffix), atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        mediapy.write_image(tmp, image)
    return path


def write_still(
    path: str | os.PathLike[str], robot: Robot, camera: str = "track", width: int = 640, height: int = 480
) -> Path:
    """A PNG of `robot` at its `hover` keyframe (its initial pose when it has none)."""
    model = robot.model()
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "hover")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return write_image(path, render_frame(model, data, camera, width, height))


def reference_path(task) -> tuple[np.ndarray, float] | None:
    """(points (PATH_SEGMENTS + 1, 3), capsule radius) of a tracking task's reference over its ramp and
    one lap; None for a task without a reference."""
    reference = getattr(task, "reference", None)
    if reference is None:
        return None
    times = np.linspace(0.0, 1.25 * reference.period, PATH_SEGMENTS + 1)
    return reference.position(times), PATH_WIDTH * task.robot.param("length_scale")


def draw_path(scene: mujoco.MjvScene, points: np.ndarray, radius: float) -> None:
    """Add the polyline through `points` to `scene` as capsules, as many as its free geoms allow."""
    for start, end in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), PATH_RGBA
        )
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, start, end)
        scene.ngeom += 1


class VideoRecorder(BaseCallback):
    """Episode-loop callback collecting frames at `config.fps` of simulation time; `frames` after the episode."""

    def __init__(self, config: VideoConfig = VideoConfig()):
        self.config = config
        self.frames: list[np.ndarray] = []
        self._renderer: mujoco.Renderer | None = None

    def on_episode_start(self, env, observation) -> None:
        physics = env.physics
        model = physics.model.ptr
        self._camera = camera_id(model, self.config.camera)
        self._renderer = make_renderer(model, self.config.width, self.config.height)
        self._model, self._data = model, physics.data.ptr
        # Above the control rate, frames must come from physics steps to show distinct instants.
        self.wants_physics_steps = self.config.fps * env.control_timestep() > 1.0 + _TIME_TOLERANCE
        self.frames = []
        self._start = float(physics.data.time)
        self._path = reference_path(env.task)
        self._capture()

    def _capture(self) -> None:
        """Render once if frame times were reached; several reached at once (fps above the rate of
        calls) share the frame."""
        elapsed = float(self._data.time) - self._start
        due = math.floor((elapsed + _TIME_TOLERANCE) * self.config.fps) + 1 - len(self.frames)
        if due > 0:
            self._renderer.update_scene(self._data, camera=self._camera)
            if self._path is not None:
                draw_path(self._renderer.scene, *self._path)
            self.frames.extend([self._renderer.render()] * due)

    def after_physics_step(self, physics) -> None:
        self._capture()

    def after_control_step(self, transition: Transition) -> None:
        if not self.wants_physics_steps:
            self._capture()

    def on_episode_end(self, record) -> None:
        """Release the GL context: one per episode, none left for interpreter shutdown to tear down."""
        self._renderer.close()
        self._renderer = None

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the last episode's frames as an mp4."""
        return write_video(path, self.frames, self.config.fps)
