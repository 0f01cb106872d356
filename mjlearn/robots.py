"""What a robot is: its MJCF file and everything derived from the compiled model.

A robot is one MJCF file in `models_xml/` (or any path): a free-floating body with four site-attached
thrust actuators and an `imu` site. Mass, hover thrust, the thrust-to-wrench mixer of eqs. (5)-(6),
actuator limits and timesteps are computed from the compiled `MjModel`, never retyped.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from mjlearn.errors import RobotSpecError, UnknownNameError

MODELS_XML = Path(os.environ.get("MJLEARN_MODELS_XML", Path(__file__).resolve().parents[1] / "models_xml"))
WRENCH_NAMES = ("T_z", "tau_z", "tau_y", "tau_x")  # row order of the mixer, as in eqs. (5)-(6)
IMU_SENSORS = ("gyro", "accelerometer", "framequat")

# Robot parameters an MJCF may set in <custom><numeric>; these defaults apply when it does not.
DEFAULT_PARAMS: dict[str, tuple[float, ...]] = {
    "control_timestep": (0.02,),  # seconds per control step (a whole number of physics steps)
    "hover_height": (1.0,),  # metres: the hover target's altitude
    "flight_box": (2.0, 2.0, 2.0),  # metres: half-widths in x, y and the altitude band around hover
    "tilt_limit": (np.pi / 4,),  # radians: tipping past this ends an episode
    "init_position_noise": (0.05,),  # metres: std of the initial position offset
    "init_angle_noise": (0.05,),  # radians: std of the initial roll/pitch/yaw
    "init_velocity_noise": (0.05,),  # m/s: std of the initial body velocity
    "init_rate_noise": (0.1,),  # rad/s: std of the initial body rates
    "exploration_sigma": (0.01,),  # newtons: default sigma_u of random exploration around hover
    "length_scale": (0.05,),  # metres: the robot's size, scales rewards and tolerances
    "episode_seconds": (10.0,),  # seconds: default episode length of a task
    "hover_bound": (0.15,),  # metres: a hover succeeds if the robot never strays further from the target
}


@dataclass(frozen=True, eq=False)
class Robot:
    """A flying robot, with the quantities the rest of mjlearn needs derived from its MJCF."""

    name: str  # the file stem: the name load_robot finds it by in models_xml/
    xml_path: Path  # the MJCF file
    body: str  # the free-floating body
    actuators: tuple[str, ...]  # the four thrust actuators, in mixer column order
    mass: float  # kg, the subtree mass of the free body
    gravity: float  # m/s^2, magnitude of the model's gravity
    inertia: np.ndarray  # kg m^2, principal moments of the free body
    physics_dt: float  # seconds per physics step
    control_dt: float  # seconds per control step
    ctrl_low: np.ndarray  # N, lower actuator limits
    ctrl_high: np.ndarray  # N, upper actuator limits
    hover_thrust: np.ndarray  # N per actuator: the thrusts that balance gravity with zero torque
    mixer: np.ndarray  # 4x4: actuator forces -> [T_z, tau_z, tau_y, tau_x] in the body frame
    params: dict[str, tuple[float, ...]] = field(repr=False)  # the custom numerics, with defaults

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def has_yaw_authority(self) -> bool:
        """Whether some thrust pattern produces a yaw torque (False for the Ionocraft, eq. 6)."""
        return bool(np.abs(self.mixer[1]).max() > 0.0)

    def param(self, name: str) -> float:
        """A scalar robot parameter (see DEFAULT_PARAMS)."""
        return float(self.params[name][0])

    def model(self) -> mujoco.MjModel:
        """A fresh compiled model."""
        return _compile(self.xml_path)


def available_robots() -> tuple[str, ...]:
    """Names of the robots shipped in models_xml/."""
    return tuple(sorted(p.stem for p in MODELS_XML.glob("*.xml")))


def load_robot(name_or_path: str | os.PathLike[str]) -> Robot:
    """A robot by name (a file in models_xml/) or by path to an MJCF file."""
    text = str(name_or_path)
    if text.endswith(".xml") or os.sep in text:
        path = Path(text)
        if not path.is_file():
            raise RobotSpecError(f"MJCF file {text!r} does not exist: expected a path to a robot's .xml")
    else:
        path = MODELS_XML / f"{text}.xml"
        if not path.is_file():
            raise UnknownNameError("robot", text, available_robots())
    return _robot_from_path(path.resolve())


@functools.cache
def _robot_from_path(path: Path) -> Robot:
    model = _compile(path)
    body_id = _free_body(model, path)
    actuators = _thrust_actuators(model, path)
    _check_imu(model, path)
    params = _params(model)
    physics_dt = float(model.opt.timestep)
    control_dt = params["control_timestep"][0]
    substeps = control_dt / physics_dt
    if substeps < 1 or abs(substeps - round(substeps)) > 1e-6:
        raise RobotSpecError(
            f"{path.name}: control_timestep {control_dt} s is not a whole number of physics steps "
            f"({physics_dt} s)"
        )
    mixer = _mixer(model, body_id, actuators)
    mass = float(model.body_subtreemass[body_id])
    gravity = float(np.linalg.norm(model.opt.gravity))
    ctrl_low = model.actuator_ctrlrange[actuators, 0].copy()
    ctrl_high = model.actuator_ctrlrange[actuators, 1].copy()
    hover = np.linalg.lstsq(mixer, np.array([mass * gravity, 0.0, 0.0, 0.0]), rcond=None)[0]
    if np.any(hover < ctrl_low) or np.any(hover > ctrl_high):
        raise RobotSpecError(
            f"{path.name}: hover thrust {hover} N lies outside the actuator range "
            f"[{ctrl_low}, {ctrl_high}]: the robot cannot hover"
        )
    for array in (ctrl_low, ctrl_high, hover, mixer):
        array.setflags(write=False)
    inertia = model.body_inertia[body_id].copy()
    inertia.setflags(write=False)
    return Robot(
        name=path.stem,
        xml_path=path,
        body=model.body(body_id).name,
        actuators=tuple(model.actuator(i).name for i in actuators),
        mass=mass,
        gravity=gravity,
        inertia=inertia,
        physics_dt=physics_dt,
        control_dt=float(control_dt),
        ctrl_low=ctrl_low,
        ctrl_high=ctrl_high,
        hover_thrust=hover,
        mixer=mixer,
        params=params,
    )


def _compile(path: Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as error:
        message = " ".join(str(error).split())
        raise RobotSpecError(f"MJCF file {path.name!r} does not compile: {message}") from None


def _free_body(model: mujoco.MjModel, path: Path) -> int:
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1 or model.jnt_qposadr[free[0]] != 0:
        raise RobotSpecError(
            f"{path.name}: expected exactly one free joint (<freejoint/>) as the first joint of the "
            f"robot's body, found {len(free)}"
        )
    if model.njnt != 1:
        raise RobotSpecError(f"{path.name}: expected only the free joint, found {model.njnt} joints")
    return int(model.jnt_bodyid[free[0]])


def _thrust_actuators(model: mujoco.MjModel, path: Path) -> list[int]:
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


def _check_imu(model: mujoco.MjModel, path: Path) -> None:
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu") < 0:
        raise RobotSpecError(f"{path.name}: expected a site named 'imu' carrying the IMU sensors")
    for sensor in IMU_SENSORS:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, _sensor_name(sensor)) < 0:
            raise RobotSpecError(
                f"{path.name}: expected a {sensor} sensor named {_sensor_name(sensor)!r} on the imu site"
            )


def _sensor_name(kind: str) -> str:
    return {"framequat": "orientation"}.get(kind, kind)


def _params(model: mujoco.MjModel) -> dict[str, tuple[float, ...]]:
    params = dict(DEFAULT_PARAMS)
    for i in range(model.nnumeric):
        adr, size = model.numeric_adr[i], model.numeric_size[i]
        params[model.numeric(i).name] = tuple(float(v) for v in model.numeric_data[adr : adr + size])
    return params


def _mixer(model: mujoco.MjModel, body_id: int, actuators: list[int]) -> np.ndarray:
    """Columns: the body-frame wrench [T_z, tau_z, tau_y, tau_x] per newton of each actuator.

    Taken from MuJoCo's own actuator forces (qfrc_actuator) at the identity attitude, where the free
    joint's translational forces are in the world frame = body frame and its torques in the body frame.
    """
    data = mujoco.MjData(model)
    mixer = np.zeros((4, len(actuators)))
    for column, actuator in enumerate(actuators):
        mujoco.mj_resetData(model, data)
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        scale = float(model.actuator_ctrlrange[actuator, 1]) or 1.0
        data.ctrl[actuator] = scale
        mujoco.mj_forward(model, data)
        force, torque = data.qfrc_actuator[0:3] / scale, data.qfrc_actuator[3:6] / scale
        mixer[:, column] = (force[2], torque[2], torque[1], torque[0])
    return mixer
