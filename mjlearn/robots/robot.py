"""What a robot is: its MJCF file and everything derived from the compiled model.

A robot is one MJCF file in `models_xml/` (or any path): a free-floating body with site-attached
actuators, any number of them (four rotor thrusts, six or eight, or Menagerie cf2's body thrust and
three moments), that command thrust, roll and pitch independently, and an IMU. Mass, hover thrust,
the thrust-to-wrench mixer of eqs. (5)-(6) and its bounded inverse (`allocation`), actuator limits
and timesteps are computed from the compiled `MjModel`, never retyped. A file
lacking what mjlearn reads (an IMU site, IMU sensors under mjlearn's names, a `track` camera) is
completed through `mujoco.MjSpec` (`robots.complete`), its physics unchanged; `Robot.notes` says how.
"""

from __future__ import annotations

import functools
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from mjlearn.core.fileio import missing_input
from mjlearn.errors import RobotSpecError, UnknownNameError
from mjlearn.robots.allocation import Allocation
from mjlearn.robots.checks import (
    check_imu,
    check_mixer,
    check_numerics,
    check_options,
    check_values,
    check_wrench,
    free_body,
    thrust_actuators,
)
from mjlearn.robots.complete import Completion, complete
from mjlearn.robots.digest import RobotIdentity, mjcf_digest
from mjlearn.robots.mixer import missing_directions, thrust_mixer, yaw_dependence
from mjlearn.robots.params import (
    MAX_SUBSTEPS,
    REALISM_KEYS,
    check_params,
    read_params,
    robot_size,
    scaled_defaults,
)
from mjlearn.robots.start_spread import recoverable_start, tilt_authority

MODELS_XML = Path(os.environ.get("MJLEARN_MODELS_XML", Path(__file__).resolve().parents[2] / "models_xml"))


@dataclass(frozen=True, eq=False)
class Robot:
    """A flying robot, with the quantities the rest of mjlearn needs derived from its MJCF."""

    name: str  # the file stem: the name load_robot finds it by in models_xml/
    xml_path: Path  # the MJCF file
    body: str  # the free-floating body
    actuators: tuple[str, ...]  # the nu actuators, in mixer column order
    mass: float  # kg, the subtree mass of the free body
    gravity: float  # m/s^2, magnitude of the model's gravity
    inertia: np.ndarray  # kg m^2, principal moments of the free body
    physics_dt: float  # seconds per physics step
    control_dt: float  # seconds per control step
    ctrl_low: np.ndarray  # N, lower actuator limits
    ctrl_high: np.ndarray  # N, upper actuator limits
    hover_thrust: np.ndarray  # N per actuator: the thrusts that balance gravity with zero torque
    mixer: np.ndarray  # 4 x nu: actuator forces -> [T_z, tau_z, tau_y, tau_x] in the body frame
    motor_tau: np.ndarray  # s per actuator: first-order lag (MuJoCo filter dynamics' dynprm), 0: none
    params: dict[str, tuple[float, ...]] = field(repr=False)  # the custom numerics, with defaults (params.py)
    size: float = 0.0  # metres: the reach of its thrust sites or of its inertia (params.robot_size)
    defaulted: tuple[str, ...] = ()  # params the file leaves out (scaled defaults, params.scaled_defaults)
    notes: tuple[str, ...] = ()  # what robots.complete added or renamed to make the file a robot
    start_spread: str = ""  # how robots.start_spread narrowed the task's starts ("": it did not)
    yaw_authority_reason: str = (
        ""  # why yaw cannot be commanded on its own ("no yaw torque", ...); "": it can
    )
    completion: Completion | None = field(default=None, repr=False)  # the completed MJCF it compiles

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def nu(self) -> int:
        """The number of actuators: the width of every action (thrusts) the rest of mjlearn passes."""
        return len(self.actuators)

    @functools.cached_property
    def allocation(self) -> Allocation:
        """Wrench -> commands inside the actuator range (mjlearn.robots.allocation)."""
        return Allocation(self.mixer, self.ctrl_low, self.ctrl_high)

    @property
    def has_yaw_authority(self) -> bool:
        """Whether yaw torque can be commanded independently of thrust, roll and pitch (False for the
        Ionocraft, eq. 6, and for Menagerie's X2, whose yaw column follows its roll column)."""
        return not self.yaw_authority_reason

    def clip(self, thrust: np.ndarray) -> np.ndarray:
        """Thrusts (..., nu) clipped to the actuator range: np.clip's result at a third of its cost on
        a few numbers (controllers and the task clip every control step)."""
        return np.minimum(np.maximum(thrust, self.ctrl_low), self.ctrl_high)

    @functools.cached_property
    def command_scale(self) -> np.ndarray:
        """(nu,) actuator commands per thrust-equivalent newton: 1 for a rotor's thrust; for an actuator
        that makes a torque (Menagerie cf2's moments), the command whose torque equals one newton at
        the robot's size. Exploration and planner noise (sigma, in newtons) is scaled by it. Read-only
        (computed once: every exploration episode asks)."""
        thrust = np.abs(self.mixer[0])
        torque = np.abs(self.mixer[1:]).max(axis=0) / self.size if self.size > 0 else np.zeros(self.nu)
        effect = np.maximum(thrust, torque)
        scale = np.where(effect > 0, 1.0 / np.where(effect > 0, effect, 1.0), 0.0)
        scale.flags.writeable = False
        return scale

    @functools.cached_property
    def hover_position(self) -> np.ndarray:
        """(3,) the point the hover task holds: above the origin at the robot's hover height. Read-only."""
        position = np.array([0.0, 0.0, self.param("hover_height")])
        position.flags.writeable = False
        return position

    @functools.cached_property
    def hover_state(self) -> np.ndarray:
        """(12,) the 12-state at the hover point, level and at rest (held by `hover_thrust`). Read-only."""
        state = np.zeros(12)
        state[:3] = self.hover_position
        state.flags.writeable = False
        return state

    @functools.cached_property
    def digest(self) -> str:
        """The MJCF digest of the compiled model (mjlearn.robots.digest): what models and datasets record."""
        return mjcf_digest(self.model())

    @property
    def identity(self) -> RobotIdentity:
        """Name, MJCF digest and file: what a model or dataset made on this robot records."""
        return RobotIdentity(self.name, self.digest, str(self.xml_path))

    @property
    def control_latency(self) -> int:
        """Whole control steps between a decision and the first step it acts in (0: at once)."""
        return int(round(self.param("control_latency")))

    @property
    def is_ideal(self) -> bool:
        """No lag, no latency, no sensor noise or bias, no randomisation: every realism key at zero."""
        return not np.any(self.motor_tau) and all(not any(self.params[k]) for k in REALISM_KEYS)

    def param(self, name: str) -> float:
        """A scalar robot parameter (see mjlearn.robots.params.DEFAULT_PARAMS)."""
        return float(self.params[name][0])

    def model(self) -> mujoco.MjModel:
        """A fresh model of the completed MJCF (a copy of its one compilation: edit it freely)."""
        return self.completion.compile() if self.completion is not None else complete(self.xml_path).compile()


def available_robots() -> tuple[str, ...]:
    """Names of the robots shipped in models_xml/."""
    return tuple(sorted(p.stem for p in MODELS_XML.glob("*.xml")))


def load_robot(name_or_path: str | os.PathLike[str]) -> Robot:
    """A robot by name (a file in models_xml/) or by path to an MJCF file."""
    text = str(name_or_path)
    if text.endswith(".xml") or os.sep in text:
        path = Path(text)
        if not path.is_file():
            raise RobotSpecError(
                f"MJCF file {text!r} {missing_input(path)}: expected a path to a robot's .xml"
            )
    else:
        path = MODELS_XML / f"{text}.xml"
        if not path.is_file():
            raise UnknownNameError("robot", text, available_robots())
    return _robot_from_path(path.resolve())


@functools.cache
def _robot_from_path(path: Path) -> Robot:
    """The robot of an MJCF file, checked whole (cached: a file is read and checked once a process)."""
    completion = complete(path)
    model = completion.compile()
    check_values(model, path)
    check_options(model, path)
    check_numerics(model, path)
    body_id = free_body(model, path)
    actuators = thrust_actuators(model, path)
    check_imu(model, path)
    mass = float(model.body_subtreemass[body_id])
    gravity = float(np.linalg.norm(model.opt.gravity))
    size = robot_size(model, body_id)
    params = read_params(model, scaled_defaults(size, mass * gravity))
    physics_dt = float(model.opt.timestep)
    control_dt = params["control_timestep"][0]
    _check_substeps(control_dt, physics_dt, path)
    check_params(params, physics_dt, path)
    motor_tau = _motor_tau(model, actuators, params, physics_dt, path)
    ctrl_low, ctrl_high, mixer, hover = _thrust_authority(model, body_id, actuators, mass * gravity, path)
    inertia = model.body_inertia[body_id].copy()
    in_file = {model.numeric(i).name for i in range(model.nnumeric)}
    headroom = np.maximum(np.minimum(hover - ctrl_low, ctrl_high - hover), 1e-9 * (ctrl_high - ctrl_low))
    params, start_spread = recoverable_start(
        params, set(params) - in_file, gravity, tilt_authority(mixer, headroom, inertia)
    )
    for array in (ctrl_low, ctrl_high, hover, mixer, motor_tau, inertia):
        array.setflags(write=False)
    for message in completion.warnings:  # collected while parsing; the robot is sound, so shown now
        warnings.warn(f"{path.name}: MuJoCo: {message}", RuntimeWarning, stacklevel=2)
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
        motor_tau=motor_tau,
        params=params,
        size=size,
        defaulted=tuple(k for k in params if k not in in_file),
        notes=completion.notes,
        start_spread=start_spread,
        yaw_authority_reason=yaw_dependence(mixer) or "",
        completion=completion,
    )


def _motor_tau(model: mujoco.MjModel, actuators, params: dict, physics_dt: float, path: Path) -> np.ndarray:
    """Each motor's time constant (s), refusing a file that varies it on motors without filter dynamics."""
    motor_tau = motor_time_constants(model, actuators, physics_dt, path)
    if any(params["motor_tau_range"]) and not np.all(motor_tau > 0):
        raise RobotSpecError(
            f"{path.name}: <numeric name='motor_tau_range'> varies the motors' time constant, but the "
            f'actuators have no filter dynamics (dyntype="filter" dynprm="tau")'
        )
    return motor_tau


def _thrust_authority(
    model: mujoco.MjModel, body_id: int, actuators, weight: float, path: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The actuators' ranges, the mixer and the hover thrusts, refusing (RobotSpecError) actuators that
    cannot command thrust, roll and pitch, or hover only at or beyond a range's edge."""
    ctrl_low = model.actuator_ctrlrange[actuators, 0].copy()
    ctrl_high = model.actuator_ctrlrange[actuators, 1].copy()
    names = [model.actuator(i).name for i in actuators]
    mixer = thrust_mixer(model, body_id, actuators)
    check_wrench(mixer, ctrl_low, ctrl_high, names, path)
    missing = missing_directions(mixer)
    if missing:
        raise RobotSpecError(
            f"{path.name}: its actuators cannot command thrust, roll and pitch independently "
            f"({'; '.join(missing)}): a flying robot needs thrust, roll and pitch among its actuated "
            f"directions (actuators {names})"
        )
    check_mixer(mixer, ctrl_high, weight, path)
    hover = hover_thrusts(mixer, weight)
    margin = 1e-9 * (ctrl_high - ctrl_low)  # at a limit, one way of moving it is gone
    if np.any(hover < ctrl_low + margin) or np.any(hover > ctrl_high - margin):
        raise RobotSpecError(
            f"{path.name}: hover thrust {hover} N lies outside the actuator range "
            f"[{ctrl_low}, {ctrl_high}] or on its edge: the robot cannot hover with authority to spare"
        )
    return ctrl_low, ctrl_high, mixer, hover


def hover_thrusts(mixer: np.ndarray, weight: float) -> np.ndarray:
    """The least-norm thrusts that balance `weight` with no torque; where none cancel the yaw torque
    as well (yaw that comes with thrust), the least-norm ones balancing thrust, roll and pitch."""
    target = np.array([weight, 0.0, 0.0, 0.0])
    hover = np.linalg.lstsq(mixer, target, rcond=None)[0]
    balanced = [0, 2, 3]  # T_z, tau_y, tau_x
    off = np.abs(mixer @ hover - target)[balanced] > 1e-9 * (np.abs(mixer) @ np.abs(hover))[balanced]
    return np.linalg.lstsq(mixer[balanced], target[balanced], rcond=None)[0] if off.any() else hover


def _check_substeps(control_dt: float, physics_dt: float, path: Path) -> None:
    """Raise RobotSpecError unless a control step is a whole number of physics steps, 1 to MAX_SUBSTEPS."""
    substeps = control_dt / physics_dt
    if substeps > MAX_SUBSTEPS:
        raise RobotSpecError(
            f"{path.name}: control_timestep {control_dt} s is {substeps:.3g} physics steps of {physics_dt} s; "
            f"at most {MAX_SUBSTEPS} are allowed (each control step would take that many MuJoCo steps)"
        )
    if substeps < 1 or abs(substeps - round(substeps)) > 1e-6:
        raise RobotSpecError(
            f"{path.name}: control_timestep {control_dt} s is not a whole number of physics steps "
            f"({physics_dt} s)"
        )


_FILTERS = (int(mujoco.mjtDyn.mjDYN_FILTER), int(mujoco.mjtDyn.mjDYN_FILTEREXACT))


def motor_time_constants(
    model: mujoco.MjModel, actuators: list[int], physics_dt: float, path: Path
) -> np.ndarray:
    """Each thrust actuator's first-order time constant: its filter `dynprm[0]`, or 0 without dynamics.

    Raises RobotSpecError for other activation dynamics, or a time constant that is not > 0 or is
    shorter than one physics step (the filter's Euler update would overshoot).
    """
    taus = np.zeros(len(actuators))
    for column, actuator in enumerate(actuators):
        name = model.actuator(actuator).name
        dyntype = int(model.actuator_dyntype[actuator])
        if dyntype == int(mujoco.mjtDyn.mjDYN_NONE):
            continue
        if dyntype not in _FILTERS:
            raise RobotSpecError(
                f"{path.name}: actuator {name!r} has dyntype {mujoco.mjtDyn(dyntype).name}; a thrust "
                f'actuator has none or a first-order lag (dyntype="filter" dynprm="tau")'
            )
        tau = float(model.actuator_dynprm[actuator, 0])
        if not tau >= physics_dt:
            raise RobotSpecError(
                f"{path.name}: actuator {name!r} dynprm (the motor time constant tau) must be at least "
                f"one physics step ({physics_dt} s), got {tau}"
            )
        taus[column] = tau
    return taus
