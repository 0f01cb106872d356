"""What an MJCF must have to be a flying robot: compiles, a positive timestep, gravity pointing down,
every number finite and within MuJoCo's bounds (`check_values`: masses, inertias, positions, gears,
ctrlranges, ... and the `<custom>` values), one free body, site thrust actuators (any number: four
rotors, six, eight, or a body thrust and moments) that can lift it, set thrust, roll and pitch
independently with authority to spare at hover, an IMU site with its sensors. Each check raises
RobotSpecError naming what is wrong, and the field.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjlearn.errors import RobotSpecError
from mjlearn.robots.digest import DEFINING_ARRAYS, DEFINING_OPTIONS

IMU_SENSORS = ("gyro", "accelerometer", "framequat")
# MuJoCo's mjMAXVAL: a larger control, force or acceleration counts as a diverged simulation (MuJoCo
# warns and resets it), so no number a robot is built from may exceed it
MJ_MAXVAL = 1e10
# array prefix -> the MJCF element its rows belong to (a dof's row: its joint's)
_ELEMENTS = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "jnt": mujoco.mjtObj.mjOBJ_JOINT,
    "dof": mujoco.mjtObj.mjOBJ_JOINT,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
}
_FIELDS = {"body_ipos": "inertial pos", "body_iquat": "inertial quat", "body_inertia": "inertia"}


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
    """Every actuator, each attached to a site and control-limited, in mixer column order: at least
    three (thrust, roll and pitch need as many independent commands; `mixer.missing_directions`)."""
    on_sites = [i for i in range(model.nu) if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_SITE]
    if model.nu < 3 or len(on_sites) != model.nu:
        raise RobotSpecError(
            f"{path.name}: expected thrust actuators attached to sites (<motor site=...>), at least three "
            f"and nothing else, found {len(on_sites)} site actuators among {model.nu}"
        )
    for i in on_sites:
        low, high = model.actuator_ctrlrange[i]
        if not model.actuator_ctrllimited[i] or not low < high:
            raise RobotSpecError(
                f"{path.name}: actuator {model.actuator(i).name!r} needs a ctrlrange with low < high"
            )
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


def check_values(model: mujoco.MjModel, path: Path) -> None:
    """Every number that defines the robot (the options and arrays the MJCF digest hashes) finite and
    within +-MJ_MAXVAL, refused naming the element and field (MuJoCo only warns about a NaN in the XML,
    and a NaN gear or an infinite ctrlrange would otherwise surface as a failed SVD or "no thrust")."""
    for name in DEFINING_OPTIONS:
        values = np.asarray(getattr(model.opt, name), dtype=float)
        why = _out_of_bounds(values)
        if why:
            raise RobotSpecError(f"{path.name}: <option {name}> {values.tolist()} {why}")
    for name in DEFINING_ARRAYS:
        values = getattr(model, name, None)
        if values is None or values.dtype.kind != "f" or name.startswith("numeric_"):  # numerics: own check
            continue
        for row, row_values in enumerate(values.reshape(len(values), -1) if values.size else ()):
            why = _out_of_bounds(row_values)
            if why:
                raise RobotSpecError(f"{path.name}: {_element(model, name, row)} {row_values.tolist()} {why}")


def _out_of_bounds(values: np.ndarray) -> str:
    """Why these values cannot define a robot ("" when they can)."""
    if np.isnan(values).any():
        return "holds NaN: every number of a robot must be finite"
    if np.isinf(values).any():
        return "is infinite: every number of a robot must be finite"
    if values.size and np.abs(values).max() > MJ_MAXVAL:
        return f"exceeds {MJ_MAXVAL:g} in magnitude, where MuJoCo counts a simulation as diverged"
    return ""


def _element(model: mujoco.MjModel, array: str, row: int) -> str:
    """The MJCF element and field of row `row` of a compiled-model array ("actuator 'thrust_1' gear")."""
    prefix, _, field = array.partition("_")
    element = int(model.dof_jntid[row]) if prefix == "dof" else row
    kind = _ELEMENTS[prefix]
    name = mujoco.mj_id2name(model, kind, element) or f"#{element}"
    tag = kind.name.removeprefix("mjOBJ_").lower()
    return f"{tag} {name!r} {_FIELDS.get(array, field)}"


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


def check_wrench(
    mixer: np.ndarray, ctrl_low: np.ndarray, ctrl_high: np.ndarray, names: list[str], path: Path
) -> None:
    """Each actuator's force and torques at the ends of its ctrlrange within MJ_MAXVAL: a gear and a
    ctrlrange each in bounds may still multiply to a wrench MuJoCo would count as diverged."""
    reach = np.abs(mixer) * np.maximum(np.abs(ctrl_low), np.abs(ctrl_high))
    for column, name in enumerate(names):
        largest = float(reach[:, column].max())
        if not largest <= MJ_MAXVAL:
            raise RobotSpecError(
                f"{path.name}: actuator {name!r} at the end of its ctrlrange gives a force or torque of "
                f"{largest:.3g}, beyond {MJ_MAXVAL:g}, where MuJoCo counts a simulation as diverged: "
                f"lower its gear or ctrlrange"
            )


def check_mixer(mixer: np.ndarray, ctrl_high: np.ndarray, weight: float, path: Path) -> None:
    """The actuators at full range lift the robot (independence: `mixer.missing_directions`)."""
    full = float(mixer[0] @ ctrl_high)
    if not full > weight:
        raise RobotSpecError(
            f"{path.name}: the thrust actuators at the top of their ctrlrange give {full:.4g} N of "
            f"thrust, not enough to lift the robot's weight {weight:.4g} N: raise the ctrlrange or gear"
        )
