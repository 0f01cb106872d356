"""The identified robot as an MJCF: a realistic variant in the form of the shipped `*_real` files.

Copied from the starting MJCF through `mujoco.MjSpec`: each thrust actuator's gear scaled by its
thrust scale (force and yaw reaction alike), the body's principal moments by the inertia scales, a
first-order motor lag (dyntype filter, dynprm tau), the rate damping as the free joint's damping,
the PWM map's curvature as `pwm_curvature` (read by the physics model for PWM logs), the gyro
offset itself as `gyro_offset` (read by the physics model; the simulator draws a bias of its size
per episode instead), and the realism numerics the `*_real` files use:
control_latency, gyro_noise, accel_noise, imu_attitude_noise (the identified noise), gyro_bias (the
identified offset's size per axis, drawn per episode as the simulator does) and the randomisation
ranges thrust_gain_range, inertia_range, motor_tau_range (the fit's 95 % intervals, relative).
The hover keyframe is rescaled so that it stays an equilibrium.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjlearn.calibration.shooting import Parameters
from mjlearn.core.fileio import atomic_write
from mjlearn.models.physics import CURVATURE, GYRO_OFFSET
from mjlearn.robots import Robot

RIGID_MARGIN = 1e-5  # relative: above the 5e-7 rounding of each of three moments written to 6 digits


def twin_spec(
    robot: Robot,
    p: Parameters,
    noise: dict | None = None,
    intervals: dict | None = None,
    data_dt: float | None = None,
) -> mujoco.MjSpec:
    """The starting robot's MjSpec with the parameters `p` (and the noise and intervals) set. `p`'s
    latency counts control steps of the log (`data_dt` s each; None: the robot's own control step);
    the twin's `control_latency` counts its own control steps, the nearest whole number to it."""
    spec = mujoco.MjSpec.from_file(str(robot.xml_path))
    scales = np.asarray(p.thrust_scale, dtype=float)
    for actuator, scale in zip(spec.actuators, scales, strict=True):
        actuator.gear = np.asarray(actuator.gear) * scale
        actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTER
        actuator.dynprm[0] = p.motor_tau
    body = spec.body(robot.body)
    body.inertia = rigid_moments(np.asarray(body.inertia) * np.asarray(p.inertia_scale))
    free = [j for j in body.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    for joint in free:  # MJCF damps a free joint's six dofs alike: the linear part is negligible drag
        joint.damping[0] = p.rate_damping
    hover = np.asarray(robot.hover_thrust) / scales
    for key in spec.keys:
        key.ctrl = hover.tolist()
        key.act = hover.tolist()
    values = {
        "control_latency": [float(latency_steps(robot, p.latency, data_dt))],
        "gyro_bias": [abs(b) for b in p.gyro_bias],
        CURVATURE: [float(p.curvature)],
        GYRO_OFFSET: [float(b) for b in p.gyro_bias],
    }
    values.update(_noise_numerics(noise or {}))
    values.update(_range_numerics(p, intervals or {}))
    for name, data in values.items():
        _set_numeric(spec, name, data)
    return spec


def rigid_moments(moments: np.ndarray) -> np.ndarray:
    """Principal moments with I_z held RIGID_MARGIN inside [|I_x - I_y|, I_x + I_y]: a body identified
    on a bound (the Ionocraft's flat plate) would otherwise fail MuJoCo's A + B >= C check by
    rounding, in the product or in the MJCF's 6 significant digits."""
    out = np.array(moments, dtype=float)
    low, high = abs(out[0] - out[1]), out[0] + out[1]
    out[2] = np.clip(out[2], low + RIGID_MARGIN * high, high * (1.0 - RIGID_MARGIN))
    return out


def latency_steps(robot: Robot, latency: int, data_dt: float | None) -> int:
    """A latency of `latency` log steps of `data_dt` s in the robot's control steps (nearest)."""
    return latency if data_dt is None else int(round(latency * data_dt / robot.control_dt))


def _noise_numerics(noise: dict) -> dict:
    out = {}
    std = {v: entry["std"] for v, entry in noise.items()}
    if all(f"g{a}" in std for a in "xyz"):
        out["gyro_noise"] = [std[f"g{a}"] for a in "xyz"]
    if all(f"a{a}" in std for a in "xyz"):
        out["accel_noise"] = [std[f"a{a}"] for a in "xyz"]
    angles = [std[a] for a in ("roll", "pitch", "yaw") if a in std]
    if angles:
        out["imu_attitude_noise"] = [float(np.mean(angles))]
    return out


def _range_numerics(p: Parameters, intervals: dict) -> dict:
    """Randomisation ranges from the 95 % intervals, relative to the identified values."""
    out = {}
    for key, name, value in (
        ("thrust_gain_range", "thrust_scale", np.asarray(p.thrust_scale)),
        ("inertia_range", "inertia_scale", np.asarray(p.inertia_scale)),
        ("motor_tau_range", "motor_tau", np.atleast_1d(p.motor_tau)),
    ):
        if name in intervals:
            half = np.mean([(hi - lo) / 2 / v for (lo, hi), v in zip(intervals[name], value)])
            out[key] = [-float(half), float(half)]
    return out


def _set_numeric(spec: mujoco.MjSpec, name: str, data: list[float]) -> None:
    for numeric in spec.numerics:
        if numeric.name == name:
            numeric.data = data
            return
    spec.add_numeric(name=name, data=data)


def write_twin(spec: mujoco.MjSpec, path: Path, header: str) -> Path:
    """Write the spec as MJCF with `header` as its leading comment (written whole or not at all)."""
    spec.compile()  # a spec that does not compile is a bug here, before anything is written
    text = spec.to_xml()
    comment = "<!-- " + header.replace("--", "- -") + " -->\n"
    with atomic_write(path, "w") as handle:
        handle.write(comment + text)
    return path
