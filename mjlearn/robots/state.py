"""The 12-state of eq. (10) and its exact conversion to and from MuJoCo's qpos/qvel.

State x = [p, v, zeta, omega]: world position p (m); body-frame velocity v (m/s, eq. 1: the free
joint's qvel[0:3] is world-frame and is rotated into the body frame); Euler angles zeta = (roll,
pitch, yaw) (rad) in the ZYX convention, R = Rz(yaw) Ry(pitch) Rx(roll) maps body to world; body
angular velocity omega (rad/s, the free joint's qvel[3:6] is already body-frame).
All functions broadcast over leading batch dimensions.
"""

from __future__ import annotations

import math

import numpy as np

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz")
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
ANGLE_NAMES = ("roll", "pitch", "yaw")
# the IMU channels (`mjlearn.sim.sensors`), named here so that logs and datasets share them without the sensor model
IMU_NAMES = ("ax", "ay", "az", "gx", "gy", "gz", "roll", "pitch", "yaw")
IMU_UNITS = ("m/s^2", "m/s^2", "m/s^2", "rad/s", "rad/s", "rad/s", "rad", "rad", "rad")
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
EULER = slice(6, 9)
RATES = slice(9, 12)


def quat_to_euler(quat: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3) roll, pitch, yaw (ZYX)."""
    return _euler(_rotation_entries(quat))


def _euler(entries: np.ndarray) -> np.ndarray:
    """(3, 3, ...) entries of R = Rz(yaw) Ry(pitch) Rx(roll) -> (..., 3) roll, pitch, yaw."""
    roll = np.arctan2(entries[2, 1], entries[2, 2])
    pitch = np.arcsin(np.clip(-entries[2, 0], -1.0, 1.0))
    return np.stack([roll, pitch, np.arctan2(entries[1, 0], entries[0, 0])], axis=-1)


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw (ZYX) -> (..., 4) unit quaternions (w, x, y, z)."""
    half = 0.5 * np.asarray(euler, dtype=float)
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


# R's nine entries (row-major) from the quaternion's products P = [xx, yy, zz, xy, xz, yz, wx, wy, wz]
# (the _FACTORS' products): R_k = BASE_k + 2 (FIRST_SIGN_k P[FIRST_k] + SECOND_SIGN_k P[SECOND_k]),
# e.g. R_00 = 1 - 2 (yy + zz), R_01 = 2 (xy - wz): the textbook formulas to the bit, in one pass for all
_FACTORS = (np.array([1, 2, 3, 1, 1, 2, 0, 0, 0]), np.array([1, 2, 3, 2, 3, 3, 1, 2, 3]))
_FIRST, _SECOND = np.array([1, 3, 4, 3, 0, 5, 4, 5, 0]), np.array([2, 8, 7, 8, 2, 6, 7, 6, 1])
_FIRST_SIGN = np.array([-1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, -1.0])
_SECOND_SIGN = np.array([-1.0, -1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 1.0, -1.0])
_BASE = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices mapping body to world."""
    return np.ascontiguousarray(np.moveaxis(_rotation_entries(quat), (0, 1), (-2, -1)))


def _rotation_entries(quat: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (3, 3, ...) their rotation matrices' entries, each a contiguous
    slab over the batch (a handful of whole-batch passes, and few calls for one quaternion)."""
    q = np.ascontiguousarray(np.moveaxis(np.asarray(quat, dtype=float), -1, 0))
    products = q[_FACTORS[0]] * q[_FACTORS[1]]
    column = (-1,) + (1,) * (q.ndim - 1)  # the constants broadcast over the batch
    first, second = (
        _FIRST_SIGN.reshape(column) * products[_FIRST],
        _SECOND_SIGN.reshape(column) * products[_SECOND],
    )
    return (_BASE.reshape(column) + 2 * (first + second)).reshape(3, 3, *q.shape[1:])


def state_from_qpos_qvel(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """(..., 7) free-joint qpos and (..., 6) qvel -> (..., 12) state of eq. (10)."""
    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    quat = qpos[..., 3:7] / np.linalg.norm(qpos[..., 3:7], axis=-1, keepdims=True)
    entries = _rotation_entries(quat)
    v_world = np.moveaxis(qvel[..., 0:3], -1, 0)
    v_body = np.moveaxis((entries * v_world[:, None]).sum(axis=0), 0, -1)  # R^T v_world
    return np.concatenate([qpos[..., 0:3], v_body, _euler(entries), qvel[..., 3:6]], axis=-1)


def qpos_qvel_from_state(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 12) state -> ((..., 7) qpos, (..., 6) qvel) for the free joint."""
    state = np.asarray(state, dtype=float)
    quat = euler_to_quat(state[..., EULER])
    v_body = np.moveaxis(state[..., VELOCITY], -1, 0)
    v_world = np.moveaxis((_rotation_entries(quat) * v_body[None]).sum(axis=1), 0, -1)  # R v_body
    qpos = np.concatenate([state[..., POSITION], quat], axis=-1)
    qvel = np.concatenate([v_world, state[..., RATES]], axis=-1)
    return qpos, qvel


def tilt(euler: np.ndarray) -> np.ndarray:
    """Angle (rad) between body z and world z, from (..., 3) Euler angles: acos(cos roll cos pitch)."""
    euler = np.asarray(euler, dtype=float)
    return np.arccos(np.clip(np.cos(euler[..., 0]) * np.cos(euler[..., 1]), -1.0, 1.0))


def wrap_angle(angle):
    """Angles wrapped into [-pi, pi): numpy arrays, torch tensors or floats, returned as the same kind."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
