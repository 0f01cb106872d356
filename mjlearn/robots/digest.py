"""The MJCF digest: a hash of what makes a robot fly the way it does, recorded by models and datasets.

Two files called `crazyflie.xml` may hold different robots; a model trained on one predicts the other
wrongly. So every dataset and model records its robot's digest, and loading one against a robot with
another digest is refused, naming both files.

The digest hashes the *compiled* model's defining content, not the XML text: the options that shape
the dynamics (timestep, gravity, integrator, fluid), every body's mass, inertia and placement, joints,
geoms (shape, size, friction, contact), sites, actuators (transmission, gear, ranges, dynamics, gain
and bias), sensors (kind, placement, noise), the `<custom>` numerics, and the names of bodies,
actuators, sites and sensors. Hashing the compiled model means that comments, formatting, attribute
order, defaults classes or a file split into `<include>`s do not change the digest (the XML text
would), while a changed value does, wherever it came from; and cosmetic parts (colours, lights,
cameras, keyframes) do not count, since they change no prediction. Floating-point values are hashed
as float32, so rounding below 1e-7 relative (a different compiler build) does not count either.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import mujoco
import numpy as np

from mjlearn.errors import MjlearnError

# Option fields and MjModel arrays that define the dynamics, sensors and robot parameters (what the
# digest hashes, and what robots.checks.check_values requires finite and within MuJoCo's bounds).
DEFINING_OPTIONS = (
    "timestep",
    "gravity",
    "wind",
    "magnetic",
    "density",
    "viscosity",
    "impratio",
    "integrator",
    "cone",
    "jacobian",
    "disableflags",
    "enableflags",
)
DEFINING_ARRAYS = (
    "body_parentid",
    "body_pos",
    "body_quat",
    "body_ipos",
    "body_iquat",
    "body_mass",
    "body_inertia",
    "jnt_type",
    "jnt_bodyid",
    "jnt_pos",
    "jnt_axis",
    "jnt_stiffness",
    "jnt_range",
    "dof_damping",
    "dof_armature",
    "dof_frictionloss",
    "geom_type",
    "geom_bodyid",
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_friction",
    "geom_contype",
    "geom_conaffinity",
    "geom_condim",
    "geom_solref",
    "geom_solimp",
    "geom_margin",
    "site_bodyid",
    "site_pos",
    "site_quat",
    "actuator_trntype",
    "actuator_trnid",
    "actuator_gear",
    "actuator_ctrlrange",
    "actuator_ctrllimited",
    "actuator_forcerange",
    "actuator_forcelimited",
    "actuator_dyntype",
    "actuator_dynprm",
    "actuator_gaintype",
    "actuator_gainprm",
    "actuator_biastype",
    "actuator_biasprm",
    "sensor_type",
    "sensor_objtype",
    "sensor_objid",
    "sensor_noise",
    "numeric_size",
    "numeric_data",
)
_NAMED = (
    (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
    (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
    (mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"),
    (mujoco.mjtObj.mjOBJ_NUMERIC, "nnumeric"),
)


def _canonical(value) -> bytes:
    array = np.asarray(value)
    if array.dtype.kind == "f":
        array = array.astype("<f4")
    elif array.dtype.kind in "iub":
        array = array.astype("<i8")
    return f"{array.shape}".encode() + np.ascontiguousarray(array).tobytes()


def mjcf_digest(model: mujoco.MjModel) -> str:
    """sha256 (hex) of the compiled model's defining content (see the module docstring)."""
    sha = hashlib.sha256()
    for name in DEFINING_OPTIONS:
        sha.update(name.encode() + _canonical(getattr(model.opt, name)))
    for name in DEFINING_ARRAYS:
        if hasattr(model, name):
            sha.update(name.encode() + _canonical(getattr(model, name)))
    for kind, count in _NAMED:
        names = [mujoco.mj_id2name(model, kind, i) or "" for i in range(getattr(model, count))]
        sha.update("\0".join(names).encode() + b"\1")
    return sha.hexdigest()


@dataclass(frozen=True)
class RobotIdentity:
    """Which robot something was made on: its name, MJCF digest and file ("" where unknown: real data,
    files written before digests were recorded)."""

    name: str
    digest: str = ""
    file: str = ""

    def check(self, made_on: RobotIdentity, what: str, error: type[MjlearnError]) -> None:
        """Raise `error` unless `made_on` (what `what` records) is this robot; digests are compared
        where both are known, names always."""
        if made_on.name != self.name:
            raise error(f"{what} was made for robot {made_on.name!r}, not {self.name!r}")
        if made_on.digest and self.digest and made_on.digest != self.digest:
            raise error(
                f"{what} was made for robot {made_on.name!r} from {made_on.file or 'an unnamed file'} "
                f"(MJCF digest {made_on.digest[:12]}), not from {self.file or 'an unnamed file'} "
                f"(MJCF digest {self.digest[:12]}): the two files describe different robots"
            )
