"""Robot parameters an MJCF sets in `<custom><numeric>`, and mjlearn's defaults for those it does not.

A new robot is a new file: everything mjlearn needs beyond MuJoCo's own model (control step, hover
point, flight box, initial-state noise, exploration noise, size, episode length, hover bound) is a
named numeric here, read from the compiled model.

Realism keys (`REALISM_KEYS`) describe how far a robot is from the ideal one: the control latency, the
IMU's rate, noise and per-episode bias, the noise of a motion-capture system's full state, the onboard
attitude filter that smooths the attitude readings, and the per-episode randomisation ranges of mass,
inertia and each motor's thrust gain and time constant. They default to zero (an ideal robot);
`check_params` refuses bad values with one line naming key and file. The motors' time constant itself
is not a key: it is the actuators' own `dynprm`, read from the model.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from mjlearn.errors import RobotSpecError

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
    # -- realism (all zero: the ideal robot) ----------------------------------------------------------
    "control_latency": (0.0,),  # whole control steps between a decision and the step it first acts in
    "imu_rate": (0.0,),  # Hz of the IMU's readings, held in between (0: a fresh reading every control step)
    "gyro_noise": (0.0, 0.0, 0.0),  # rad/s: std of each gyro reading, per axis
    "gyro_bias": (0.0, 0.0, 0.0),  # rad/s: std of the gyro's constant offset drawn per episode, per axis
    "accel_noise": (0.0, 0.0, 0.0),  # m/s^2: std of each accelerometer reading, per axis
    "accel_bias": (0.0, 0.0, 0.0),  # m/s^2: std of the accelerometer's per-episode offset, per axis
    "imu_attitude_noise": (0.0,),  # rad: std of roll, pitch, yaw from the IMU's orientation output
    "mocap_position_noise": (0.0,),  # m: std of x, y, z in the full-state observation
    "mocap_velocity_noise": (0.0,),  # m/s: std of vx, vy, vz in the full-state observation
    "mocap_attitude_noise": (0.0,),  # rad: std of roll, pitch, yaw in the full-state observation
    "attitude_filter_tau": (0.0,),  # s: the onboard attitude filter's time constant (0: raw readings)
    "mass_range": (0.0, 0.0),  # relative (min, max): mass x (1 + U(min, max)), drawn per episode
    "inertia_range": (0.0, 0.0),  # relative (min, max): all principal moments x (1 + U(min, max))
    "thrust_gain_range": (0.0, 0.0),  # relative (min, max): each motor's force per command, per episode
    "motor_tau_range": (0.0, 0.0),  # relative (min, max): each motor's time constant, per episode
}
REALISM_KEYS = tuple(DEFAULT_PARAMS)[tuple(DEFAULT_PARAMS).index("control_latency") :]
TASK_KEYS = tuple(DEFAULT_PARAMS)[: tuple(DEFAULT_PARAMS).index("control_latency")]
# task keys that must be > 0 (the others: >= 0); tilt_limit also <= pi
_POSITIVE = (
    "control_timestep",
    "hover_height",
    "flight_box",
    "tilt_limit",
    "length_scale",
    "episode_seconds",
    "hover_bound",
)
MAX_SUBSTEPS = 10_000  # physics steps per control step (the shipped robots take 10)
MAX_EPISODE_STEPS = 10_000_000  # control steps per episode: over a day at 100 Hz
RANGE_KEYS = ("mass_range", "inertia_range", "thrust_gain_range", "motor_tau_range")
_PER_AXIS = ("gyro_noise", "gyro_bias", "accel_noise", "accel_bias")


# The robot DEFAULT_PARAMS describe: 5 cm across, 27 g (the Crazyflie). A file that leaves a parameter
# out gets it scaled from these by its own size and weight (see `scaled_defaults`).
REFERENCE_SIZE = 0.05  # metres
REFERENCE_WEIGHT = 0.027 * 9.81  # newtons
_LENGTHS = ("hover_height", "flight_box", "init_position_noise", "length_scale", "hover_bound")
_SPEEDS = ("init_velocity_noise",)  # m/s: scale with sqrt(size), as at equal Froude number
_RATES = ("init_rate_noise",)  # 1/s: scale with 1 / sqrt(size)
_FORCES = ("exploration_sigma",)  # newtons: scale with the weight


def robot_size(model: mujoco.MjModel, body_id: int) -> float:
    """Metres: the larger of the thrust sites' farthest horizontal reach from the centre of mass and the
    radius of a uniform disc with the body's mass and largest principal moment (a robot driven
    through one central site, like Menagerie's cf2, has no arm to measure)."""
    centre = model.body_ipos[body_id]
    reach = [
        float(np.linalg.norm(model.site_pos[model.actuator_trnid[i, 0], 0:2] - centre[0:2]))
        for i in range(model.nu)
        if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_SITE
        and model.site_bodyid[model.actuator_trnid[i, 0]] == body_id
    ]
    mass = float(model.body_mass[body_id])
    disc = float(np.sqrt(2.0 * model.body_inertia[body_id].max() / mass)) if mass > 0 else 0.0
    return max([disc, *reach])


def scaled_defaults(size: float, weight: float) -> dict[str, tuple[float, ...]]:
    """DEFAULT_PARAMS for a robot `size` metres across weighing `weight` newtons: lengths scale with
    the size, speeds with its square root, rates with the inverse square root, forces with the weight;
    angles and times stay (Menagerie's 1.3 kg X2, 30 cm by its inertia, hovers at 6.1 m with a
    0.91 m hover bound, not at the Crazyflie's 1 m and 15 cm)."""
    if not (size > 0 and weight > 0):
        return dict(DEFAULT_PARAMS)
    ratio, force = size / REFERENCE_SIZE, weight / REFERENCE_WEIGHT
    factors = {
        **{k: ratio for k in _LENGTHS},
        **{k: ratio**0.5 for k in _SPEEDS},
        **{k: ratio**-0.5 for k in _RATES},
        **{k: force for k in _FORCES},
    }
    return {k: tuple(v * factors.get(k, 1.0) for v in values) for k, values in DEFAULT_PARAMS.items()}


def read_params(
    model: mujoco.MjModel, defaults: dict[str, tuple[float, ...]] | None = None
) -> dict[str, tuple[float, ...]]:
    """Every `<custom><numeric>` of the model, over `defaults` (DEFAULT_PARAMS unless given)."""
    params = dict(DEFAULT_PARAMS if defaults is None else defaults)
    for i in range(model.nnumeric):
        adr, size = model.numeric_adr[i], model.numeric_size[i]
        params[model.numeric(i).name] = tuple(float(v) for v in model.numeric_data[adr : adr + size])
    for key in _PER_AXIS:
        if len(params[key]) == 1:
            params[key] = params[key] * 3
    return params


def check_params(params: dict[str, tuple[float, ...]], physics_dt: float, path: Path) -> None:
    """Refuse realism values that cannot describe a robot, in one line naming the key and the file.

    Raises RobotSpecError for a task parameter out of range (`_check_task_params`), a negative or
    fractional latency, a negative noise or bias, a wrong number of values, an IMU period that is not a
    whole number of physics steps, or a range with min > max (or one that would make a factor <= 0).
    """

    def refuse(key: str, why: str) -> None:
        raise RobotSpecError(f"{path.name}: <numeric name={key!r}> {why}, got {list(params[key])}")

    _check_task_params(params, refuse)
    _check_counts_and_finite(params, REALISM_KEYS, refuse)
    latency = params["control_latency"][0]
    if latency < 0 or latency != round(latency):
        refuse("control_latency", "must be a whole number of control steps >= 0")
    rate = params["imu_rate"][0]
    if rate < 0:
        refuse("imu_rate", "must be >= 0 Hz (0: a reading every control step)")
    if rate > 0:
        steps = 1.0 / (rate * physics_dt)
        if steps < 1 - 1e-9 or abs(steps - round(steps)) > 1e-6:
            refuse("imu_rate", f"must have a period that is a whole number of physics steps ({physics_dt} s)")
    noises = ("imu_attitude_noise", "mocap_position_noise", "mocap_velocity_noise", "mocap_attitude_noise")
    for key in (*_PER_AXIS, *noises, "attitude_filter_tau"):
        if min(params[key]) < 0:
            refuse(key, "must be >= 0")
    for key in RANGE_KEYS:
        low, high = params[key]
        if low > high:
            refuse(key, "must be (min, max) with min <= max")
        if low <= -1:
            refuse(key, "must keep the factor 1 + min > 0 (min > -1)")


def _check_task_params(params: dict[str, tuple[float, ...]], refuse) -> None:
    """The task's numbers (hover point, flight box, noises, episode length) finite and in range, the
    defaults scaled to the robot's size included (a huge robot could scale them to inf)."""
    _check_counts_and_finite(params, TASK_KEYS, refuse)
    for key in TASK_KEYS:
        values = params[key]
        if key in _POSITIVE and min(values) <= 0:
            refuse(key, "must be > 0")
        if min(values) < 0:
            refuse(key, "must be >= 0")
    if params["tilt_limit"][0] > math.pi:
        refuse("tilt_limit", "must be at most pi radians")
    steps = params["episode_seconds"][0] / params["control_timestep"][0]
    if steps < 1:
        refuse("episode_seconds", f"must be at least one control step ({params['control_timestep'][0]} s)")
    if steps > MAX_EPISODE_STEPS:
        refuse("episode_seconds", f"must be at most {MAX_EPISODE_STEPS} control steps")


def _check_counts_and_finite(params: dict[str, tuple[float, ...]], keys: tuple[str, ...], refuse) -> None:
    """Each of `keys` holds as many values as its default, every one finite."""
    for key in keys:
        values = params[key]
        expected = len(DEFAULT_PARAMS[key])
        if len(values) != expected:
            refuse(key, f"needs {expected} value{'s' if expected > 1 else ''}")
        if not all(math.isfinite(v) for v in values):
            refuse(key, "must be finite")
