"""Speed of rendering, video encoding and a PID rollout, each beside its reference.

- `render_fps`: render-only frames/s at 320x240 (target >= 300 on software GL).
- `encode_fps`: render + h264 encode frames/s at 320x240, the whole `VideoRecorder` path from
  frames to a written mp4 (target >= 200 on software GL).
- `rollout_throughput`: control and physics steps/s of a PID rollout in the loop, beside a bare
  Python loop of `mujoco.mj_step` on the same model.
"""

from __future__ import annotations

import functools
import os
import tempfile
import time

import mujoco
import numpy as np

from mjlearn import suite
from mjlearn.bench.timing import measure
from mjlearn.controllers.pid import PIDController
from mjlearn.robots import load_robot
from mjlearn.robots.state import qpos_qvel_from_state
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.sim.render import make_renderer, write_video

WIDTH, HEIGHT = 320, 240  # the default video size
ROBOTS = ("crazyflie", "ionocraft")
CAMERA = "track"


def _context() -> dict:
    """What the figures depend on: GL backend, image size, and how busy the machine was."""
    return {
        "backend": os.environ.get("MUJOCO_GL"),
        "size": f"{WIDTH}x{HEIGHT}",
        "load_1min": os.getloadavg()[0],
    }


def _hover_poses(name: str, frames: int) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    """A model, its data and `frames` qpos of a PID hover, so each frame shows a new pose."""
    env = suite.load(name, "hover", task_kwargs={"random": 0})
    recorder = Recorder()
    robot = env.task.robot
    run_episode(env, PIDController(robot), [recorder], seconds=frames * robot.control_dt)
    qpos, _ = qpos_qvel_from_state(recorder.dataset().states[:frames])
    model = robot.model()
    return model, mujoco.MjData(model), qpos


def _render_all(model, data, renderer, qpos: np.ndarray, camera: int) -> list[np.ndarray]:
    frames = []
    for pose in qpos:
        data.qpos[:7] = pose
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera=camera)
        frames.append(renderer.render())
    return frames


def render_fps(quick: bool = False) -> dict:
    """Render-only frames/s per robot from the tracking camera."""
    n = 60 if quick else 300
    result: dict = {**_context(), "target": 300}
    for name in ROBOTS:
        model, data, qpos = _hover_poses(name, n)
        with make_renderer(model, WIDTH, HEIGHT) as renderer:
            camera = model.camera(CAMERA).id
            cpu_start = time.process_time()
            timing = measure(functools.partial(_render_all, model, data, renderer, qpos, camera), repeats=3)
            cpu_s = time.process_time() - cpu_start
        result[name] = {
            "fps": n / timing["median_s"],
            "spread": timing["spread"],
            # frames per CPU-second of this process (all GL threads): steadier than wall time under load
            "cpu_fps": n * (timing["repeats"] + 1) / cpu_s,
        }
    return result


def encode_fps(quick: bool = False) -> dict:
    """Render + encode frames/s: frames rendered, then written as an h264 mp4 (atomically)."""
    n = 60 if quick else 300
    name = "crazyflie"
    model, data, qpos = _hover_poses(name, n)
    with tempfile.TemporaryDirectory() as tmp, make_renderer(model, WIDTH, HEIGHT) as renderer:
        camera = model.camera(CAMERA).id
        path = os.path.join(tmp, "bench.mp4")

        def film() -> None:
            write_video(path, _render_all(model, data, renderer, qpos, camera), fps=30.0)

        both = measure(film, repeats=3)
        frames = _render_all(model, data, renderer, qpos, camera)
        encode = measure(lambda: write_video(path, frames, fps=30.0), repeats=3)
    return {
        **_context(),
        "robot": name,
        "fps": n / both["median_s"],
        "encode_only_fps": n / encode["median_s"],
        "spread": both["spread"],
        "target": 200,
    }


def _bare_mj_step(model: mujoco.MjModel, steps: int) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    for _ in range(steps):
        mujoco.mj_step(model, data)


def rollout_throughput(quick: bool = False) -> dict:
    """Control and physics steps/s of PID flights in the episode loop (sim.loop), and the bare mj_step rate."""
    result: dict = {}
    for name in ROBOTS:
        robot = load_robot(name)
        steps = 200 if quick else 1000
        env = suite.load(name, "hover", task_kwargs={"random": 0})
        controller = PIDController(robot, target=env.task.target)
        seconds = steps * robot.control_dt
        loop = measure(functools.partial(run_episode, env, controller, seconds=seconds), repeats=3)
        physics_steps = steps * robot.n_substeps
        model = robot.model()
        bare = measure(functools.partial(_bare_mj_step, model, physics_steps), repeats=3)
        result[name] = {
            "control_steps_per_s": steps / loop["median_s"],
            "physics_steps_per_s": physics_steps / loop["median_s"],
            "bare_mj_step_per_s": physics_steps / bare["median_s"],
            "ratio_to_bare": bare["median_s"] / loop["median_s"],
            "substeps": robot.n_substeps,
        }
    return result
