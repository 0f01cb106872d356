"""A family of multirotors from a few numbers: `Airframe(...)` -> an MJCF text in the shipped files' form.

Used by `scripts/make_multirotor.py` and the tests, to prove that any airframe flies, not only the
shipped ones. The file it writes is self-contained (the shared scene inlined), so it loads with
`--robot PATH` from anywhere:
- one free body of the given mass; inertia given, or derived from mass and arm as the Crazyflie's
  proportions (I_xx = I_yy = 0.3 m L^2, I_zz = 0.5 m L^2; its cf2x values are 0.33 and 0.51);
- n rotor sites on a circle of radius `arm` (X layout: the first rotor half a spacing off the nose;
  plus: on it), each a site thrust actuator with thrust 0 .. thrust_to_weight m g / n and an
  alternating yaw reaction of `yaw_coefficient` metres per newton (default 0.1 arm: Menagerie X2's
  0.0201 m at 0.23 m); a first-order motor lag (filter dynamics) when motor_tau > 0;
- the physics step a whole fraction of the control step, at most a tenth of it and half the motor
  time constant; the control step in `<custom>` (every other parameter is left to mjlearn's rules);
- the IMU site and sensors, and a `track` camera scaled to the arm.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from mjlearn.errors import ConfigError, check_positive

LAYOUTS = ("x", "plus")
_SCENE = Path(__file__).resolve().parents[2] / "models_xml" / "common" / "scene.xml"


@dataclass(frozen=True)
class Airframe:
    """A symmetric multirotor: what `mjcf` needs to write one."""

    name: str = "multirotor"
    rotors: int = 4  # an even number >= 4, spinning in alternating directions
    layout: str = "x"  # "x": rotors straddle the nose; "plus": the first rotor on it
    mass: float = 0.3  # kg
    arm: float = 0.1  # metres from the centre to each rotor
    inertia: tuple[float, float, float] | None = None  # kg m^2 (principal); None: from mass and arm
    thrust_to_weight: float = 2.0  # all rotors at full thrust over the weight
    motor_tau: float = 0.0  # seconds: first-order motor lag (0: thrust follows the command at once)
    control_dt: float = 0.02  # seconds per control step
    yaw_coefficient: float | None = None  # metres: yaw torque per newton of thrust; None: 0.1 arm
    gravity: float = 9.81  # m/s^2

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", self.name):
            raise ConfigError(f"airframe name must be a word (letters, digits, _ . -), got {self.name!r}")
        if self.rotors < 4 or self.rotors % 2:
            raise ConfigError(f"rotors must be an even number >= 4 (alternating spin), got {self.rotors}")
        if self.layout not in LAYOUTS:
            raise ConfigError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        for name in ("mass", "arm", "control_dt", "gravity"):
            check_positive(name, getattr(self, name))
        check_positive("motor_tau", self.motor_tau, allow_zero=True)
        if not (math.isfinite(self.thrust_to_weight) and self.thrust_to_weight > 1):
            raise ConfigError(f"thrust_to_weight must exceed 1 to lift off, got {self.thrust_to_weight}")
        if self.inertia is not None:
            if len(self.inertia) != 3:
                raise ConfigError(f"inertia needs 3 principal moments, got {list(self.inertia)}")
            for value in self.inertia:
                check_positive("inertia", value)
        if self.yaw_coefficient is not None:
            check_positive("yaw_coefficient", self.yaw_coefficient)

    @property
    def principal_inertia(self) -> tuple[float, float, float]:
        """kg m^2: as given, or the Crazyflie's proportions of m L^2 (module docstring)."""
        if self.inertia is not None:
            return tuple(float(v) for v in self.inertia)
        scale = self.mass * self.arm**2
        return (0.3 * scale, 0.3 * scale, 0.5 * scale)

    @property
    def rotor_thrust(self) -> float:
        """N: one rotor's full thrust."""
        return self.thrust_to_weight * self.mass * self.gravity / self.rotors

    @property
    def physics_dt(self) -> float:
        """s: the control step split into at least 10 physics steps, each at most half the motor lag."""
        steps = 10 if self.motor_tau == 0 else max(10, math.ceil(2.0 * self.control_dt / self.motor_tau))
        return self.control_dt / steps

    def rotor_positions(self) -> list[tuple[float, float]]:
        """(x, y) of each rotor, counter-clockwise from the nose (+x); a coordinate within 1e-12 arm of
        zero is zero (cos 90 degrees is 6e-17, not 0)."""
        offset = math.pi / self.rotors if self.layout == "x" else 0.0
        angles = [offset + 2.0 * math.pi * k / self.rotors for k in range(self.rotors)]
        return [
            (_snapped(self.arm * math.cos(a), self.arm), _snapped(self.arm * math.sin(a), self.arm))
            for a in angles
        ]


def _snapped(value: float, scale: float) -> float:
    """`value`, or 0 within 1e-12 `scale` of it."""
    return 0.0 if abs(value) < 1e-12 * scale else value


def mjcf(frame: Airframe) -> str:
    """The airframe as an MJCF document (see the module docstring)."""
    inertia = " ".join(f"{v:.6g}" for v in frame.principal_inertia)
    arm, hull = frame.arm, 0.35 * frame.arm
    prop = 0.9 * arm * math.sin(math.pi / frame.rotors)  # propeller radius: neighbours do not overlap
    rotors = frame.rotor_positions()
    bodies = "\n".join(
        f'      <geom name="arm_{i}" type="capsule" fromto="0 0 0 {x:.6g} {y:.6g} 0" size="{0.05 * arm:.4g}" '
        f'material="frame" mass="0" contype="0" conaffinity="0"/>\n'
        f'      <geom name="prop_{i}" type="cylinder" pos="{x:.6g} {y:.6g} {0.15 * arm:.4g}" '
        f'size="{prop:.4g} {0.02 * arm:.4g}" material="{"front" if x > 0 else "back"}" mass="0" '
        f'contype="0" conaffinity="0"/>\n'
        f'      <site name="rotor_{i}" pos="{x:.6g} {y:.6g} 0" size="{0.08 * arm:.4g}" group="4"/>'
        for i, (x, y) in enumerate(rotors, start=1)
    )
    actuators = "\n".join(_actuator(frame, i) for i in range(1, frame.rotors + 1))
    distance = 6.0 * arm
    return f"""<!-- {frame.name}: a generated {frame.rotors}-rotor ({frame.layout} layout), by scripts/make_multirotor.py.
  mass {frame.mass:g} kg, arm {arm:g} m, inertia {inertia} kg m^2, thrust-to-weight {frame.thrust_to_weight:g},
  motor time constant {frame.motor_tau:g} s, control step {frame.control_dt:g} s (physics {frame.physics_dt:.6g} s).
  Rules: mjlearn.robots.family's docstring. -->
<mujoco model="{frame.name}">
{_scene()}
  <compiler angle="radian"/>
  <option timestep="{frame.physics_dt:.9g}" gravity="0 0 {-frame.gravity:g}" density="0" viscosity="0"/>

  <custom>
    <numeric name="control_timestep" data="{frame.control_dt:.9g}"/>
  </custom>

  <asset>
    <material name="floor" texture="grid" texuniform="true" texrepeat="{0.2 / arm:.4g} {0.2 / arm:.4g}" reflectance="0"/>
  </asset>

  <worldbody>
    <geom name="floor" type="plane" size="{200 * arm:.4g} {200 * arm:.4g} 0.5" material="floor" contype="1" conaffinity="1"/>
    <light name="sun" pos="0 0 {50 * arm:.4g}" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <body name="{frame.name}" pos="0 0 {20 * arm:.4g}">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="{frame.mass:.9g}" diaginertia="{inertia}"/>
      <camera name="track" mode="trackcom" pos="{distance:.4g} {-distance:.4g} {0.72 * distance:.4g}" xyaxes="0.707 0.707 0 -0.38 0.38 0.84" fovy="45"/>
      <geom name="hull" type="box" size="{hull:.4g} {hull:.4g} {0.12 * arm:.4g}" material="board" mass="0" contype="1" conaffinity="1"/>
      <site name="imu" pos="0 0 0" size="{0.05 * arm:.4g}" group="4"/>
{bodies}
    </body>
  </worldbody>

  <actuator>
{actuators}
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
"""


def _actuator(frame: Airframe, index: int) -> str:
    """Rotor `index`'s thrust actuator: counter-clockwise rotors (odd) react clockwise (-yaw)."""
    yaw = frame.yaw_coefficient if frame.yaw_coefficient is not None else 0.1 * frame.arm
    sign = -1.0 if index % 2 else 1.0
    common = (
        f'name="thrust_{index}" site="rotor_{index}" gear="0 0 1 0 0 {sign * yaw:.6g}" '
        f'ctrllimited="true" ctrlrange="0 {frame.rotor_thrust:.9g}"'
    )
    if frame.motor_tau == 0:
        return f"    <motor {common}/>"
    return (
        f'    <general {common} dyntype="filter" dynprm="{frame.motor_tau:.9g}" gaintype="fixed" '
        f'gainprm="1" biastype="none"/>'
    )


def _scene() -> str:
    """The shared scene's elements (models_xml/common/scene.xml), inlined: a generated file needs no
    `common/` folder beside it."""
    text = re.sub(r"<!--.*?-->", "", _SCENE.read_text(), flags=re.DOTALL)
    inner = re.search(r"<mujoco>(.*)</mujoco>", text, flags=re.DOTALL)
    return inner.group(1).strip("\n") if inner else ""
