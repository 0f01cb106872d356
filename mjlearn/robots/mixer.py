"""The thrust-to-wrench mixer of eqs. (5)-(6), taken from MuJoCo's own actuator forces, and what its
rank says: thrust, roll and pitch must be independent to fly at all; yaw counts only when independent
of them too (`yaw_authority`)."""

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


def _rank(rows: np.ndarray) -> int:
    """Rank of the mixer rows, each scaled to unit length first (thrust in N, torques in N m)."""
    norms = np.linalg.norm(rows, axis=1, keepdims=True)
    unit = np.divide(rows, norms, out=np.zeros_like(rows), where=norms > 0)
    singular = np.linalg.svd(unit, compute_uv=False)
    return int(np.sum(singular > _RANK_TOLERANCE * max(1.0, singular.max(initial=0.0))))


_RANK_TOLERANCE = 1e-9
_THRUST, _YAW, _PITCH, _ROLL = range(4)  # rows of the mixer (WRENCH_NAMES)


def independent_thrust_roll_pitch(mixer: np.ndarray) -> bool:
    """Whether the actuators can set total thrust, roll torque and pitch torque independently."""
    return _rank(mixer[[_THRUST, _PITCH, _ROLL]]) == 3


def yaw_authority(mixer: np.ndarray) -> tuple[bool, str]:
    """(whether the robot can yaw at will, why not). Yaw counts only when its row of the mixer is
    independent of the thrust, roll and pitch rows: a yaw torque that always comes with a roll torque
    (the yaw column equal to the roll column) cannot be commanded without tipping the robot."""
    if not np.any(mixer[_YAW]):
        return False, "no yaw torque"
    if _rank(mixer[[_YAW, _PITCH, _ROLL]]) < _rank(mixer[[_PITCH, _ROLL]]) + 1:
        return False, "yaw not independent of roll/pitch"
    if _rank(mixer) < 4:
        return False, "yaw not independent of thrust/roll/pitch"
    return True, ""
