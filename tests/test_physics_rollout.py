"""The physics model's open loop carries the motors from row to row (issue 40): a lagged motor's
state is MuJoCo's filter activation, which one row hands the next instead of restarting it at the
row's previous command."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from mjlearn.calibration.shooting import Parameters
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.data.history import window_at
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import make_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import qpos_qvel_from_state

LAGGING = Parameters((1.1, 0.9, 1.05, 0.95), 0.0, (1.2, 0.8, 1.1), 0.04, 0, (0.0, 0.0, 0.0), 2e-5)


def lagging_flights(tmp_path, episodes: int = 6, steps: int = 60):
    """Flights of a Crazyflie with a 40 ms motor lag and rate damping, logged as the nominal robot's."""
    twin = write_twin(twin_spec(load_robot("crazyflie"), LAGGING), tmp_path / "crazyflie_twin.xml", "test")
    config = CollectConfig(robot=str(twin), controller="pid-noise", episodes=episodes, steps=steps, obs="imu")
    data = collect(config)[0]
    meta = data.meta.replace(robot="crazyflie", robot_digest="", robot_file="")
    return twin, dataclasses.replace(data, meta=meta)


def test_open_loop_is_one_mujoco_rollout_of_the_twin(tmp_path):
    """Ten rows from a logged start: the rates the model predicts are those of a single MuJoCo rollout
    of the twin from that start with the motors at the previous command, to float64 rounding of the
    rates' size."""
    twin, data = lagging_flights(tmp_path, episodes=1, steps=30)
    model = make_model("physics", "crazyflie", data.variables, options={"history": 1, "robot": str(twin)})
    model.fit(data)
    _, observations, actions = data.episode(0)
    start, rows = 12, 10
    window = window_at(observations, actions, start, 1)
    predicted = model.open_loop(
        torch.as_tensor(observations[start : start + 1]),
        torch.as_tensor(actions[None, start : start + rows]),
        context=torch.as_tensor(window[None]),
    )[0, 1:].numpy()
    robot = load_robot(twin)
    mj = robot.model()
    state = np.zeros(12)
    state[2] = robot.param("hover_height")
    names = list(data.variables)
    state[6:9] = observations[start, [names.index(v) for v in ("roll", "pitch", "yaw")]]
    state[9:12] = observations[start, [names.index(v) for v in ("gx", "gy", "gz")]]
    qpos, qvel = qpos_qvel_from_state(state[None])
    full = np.empty(mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(mj, mujoco.MjData(mj), full, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    full[1 : 1 + mj.nq], full[1 + mj.nq : 1 + mj.nq + mj.nv] = qpos[0], qvel[0]
    full[1 + mj.nq + mj.nv :][: mj.na] = actions[start - 1]  # the motors at the previous command
    substeps = round(robot.control_dt / mj.opt.timestep)
    control = np.repeat(actions[start : start + rows], substeps, axis=0)
    control = np.concatenate([control, control[-1:]])[None]  # one step more: the last row's reading
    _, sensors = mj_rollout.rollout(mj, mujoco.MjData(mj), full[None], control)
    gyro = mj.sensor("gyro").adr[0]
    reference = sensors[0, substeps::substeps, gyro : gyro + 3]  # at each row's end state
    rates = predicted[:, [names.index(v) for v in ("gx", "gy", "gz")]]
    scale = np.abs(reference).max()
    np.testing.assert_allclose(rates, reference, rtol=0, atol=1e3 * np.finfo(float).eps * scale)
