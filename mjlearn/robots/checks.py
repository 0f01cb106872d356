"""What an MJCF must have to be a flying robot: compiles, a positive timestep, gravity pointing down,
finite `<custom>` values, one free body, four thrust actuators on sites that can lift it and set thrust,
roll and pitch independently, an IMU site with its sensors. Each check raises RobotSpecError naming
what is wrong.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjlearn.errors import RobotSpecError

IMU_SENSORS = ("gyro", "accelerometer", "framequat")


def free_body(model: mujoco.MjModel, path: Path) -> int:
    """The id of the one free-floating body (its free joint first, and no other joint)."""
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1 or model.jnt_qposadr[free[0]] != 0:
        raise RobotSpecError(
            f"{path.name}: expected exactly one free joint (<freejoint/>) as the first joint of the "
            f"robot's body, found {len(free)}"
        )
    if model.njnt != 1:
        raise RobotSpecError(f"{path.name}: expected only the free joint, found {model.njnt} joints")
    return int(model.jnt_bodyid[free[0]])


def thrust_actuators(model: mujoco.MjModel, path: Path) -> list[int]:
    """The four site-attached, control-limited actuators, in mixer column order."""
    on_sites = [i for i in range(model.nu) if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_SITE]
    if model.nu != 4 or len(on_sites) != 4:
        raise RobotSpecError(
            f"{path.name}: expected four thrust actuators attached to sites (<motor site=...>), found "
            f"{len(on_sites)} site actuators among {model.nu}"
        )
    for i in on_sites:
        if not model.actuator_ctrllimited[i]:
            raise RobotSpecError(f"{path.name}: actuator {model.actuator(i).name!r} needs a ctrlrange")
    return on_sites


def check_imu(model: mujoco.MjModel, path: Path) -> None:
    """An `imu` site with a gyro, an accelerometer and a framequat named `orientation`."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu") < 0:
        raise RobotSpecError(f"{path.name}: expected a site named 'imu' carrying the IMU sensors")
    for sensor in IMU_SENSORS:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor_name(sensor)) < 0:
            raise RobotSpecError(
                f"{path.name}: expected a {sensor} sensor named {sensor_name(sensor)!r} on the imu site"
            )


def sensor_name(kind: str) -> str:
    """The name mjlearn expects for a sensor of this kind."""
    return {"framequat": "orientation"}.get(kind, kind)


def check_options(model: mujoco.MjModel, path: Path) -> None:
    """A positive, finite timestep and gravity pointing straight down (-z), as the state convention needs."""
    timestep = float(model.opt.timestep)
    if not (np.isfinite(timestep) and timestep > 0):
        raise RobotSpecError(
            f"{path.name}: <option timestep> must be a number of seconds > 0, got {timestep}"
        )
    gravity = np.asarray(model.opt.gravity, dtype=float)
    g = float(np.linalg.norm(gravity)) if np.all(np.isfinite(gravity)) else float("nan")
    if not (g > 0 and gravity[2] < 0 and np.linalg.norm(gravity[:2]) <= 1e-9 * g):
        raise RobotSpecError(
            f"{path.name}: <option gravity> must point down (0 0 -g with g > 0), got {gravity.tolist()}"
        )


def check_numerics(model: mujoco.MjModel, path: Path) -> None:
    """Every `<custom><numeric>` value finite (MuJoCo only warns about a NaN in the XML)."""
    for i in range(model.nnumeric):
        adr, size = model.numeric_adr[i], model.numeric_size[i]
        values = model.numeric_data[adr : adr + size]
        if not np.all(np.isfinite(values)):
            raise RobotSpecError(
                f"{path.name}: <custom><numeric name={model.numeric(i).name!r}> must be finite, "
                f"got {values.tolist()}"
            )


def check_mixer(mixer: np.ndarray, ctrl_high: np.ndarray, weight: float, path: Path) -> None:
    """The actuators at full range lift the robot (independence: `mixer.missing_directions`)."""
    full = float(mixer[0] @ ctrl_high)
    if not full > weight:
        raise RobotSpecError(
            f"{path.name}: the thrust actuators at the top of their ctrlrange give {full:.4g} N of "
            f"thrust, not enough to lift the robot's weight {weight:.4g} N: raise the ctrlrange or gear"
        )
