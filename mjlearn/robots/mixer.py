"""The thrust-to-wrench mixer of eqs. (5)-(6), taken from MuJoCo's own actuator forces."""

from __future__ import annotations

import mujoco
import numpy as np

WRENCH_NAMES = ("T_z", "tau_z", "tau_y", "tau_x")  # row order of the mixer, as in eqs. (5)-(6)


def thrust_mixer(model: mujoco.MjModel, body_id: int, actuators: list[int]) -> np.ndarray:
    """Columns: the body-frame wrench [T_z, tau_z, tau_y, tau_x] per newton of each actuator.

    Taken from MuJoCo's own actuator forces (qfrc_actuator) at the identity attitude, where the free
    joint's translational forces are in the world frame = body frame and its torques in the body frame.
    An actuator with a first-order lag (filter dynamics) is taken at steady state: activation = control.
    """
    data = mujoco.MjData(model)
    mixer = np.zeros((4, len(actuators)))
    for column, actuator in enumerate(actuators):
        mujoco.mj_resetData(model, data)
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        scale = float(model.actuator_ctrlrange[actuator, 1]) or 1.0
        data.ctrl[actuator] = scale
        if model.actuator_actadr[actuator] >= 0:
            data.act[model.actuator_actadr[actuator]] = scale
        mujoco.mj_forward(model, data)
        force, torque = data.qfrc_actuator[0:3] / scale, data.qfrc_actuator[3:6] / scale
        mixer[:, column] = (force[2], torque[2], torque[1], torque[0])
    return mixer
