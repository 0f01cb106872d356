"""A third robot for tests: a larger quadrotor written as a self-contained MJCF file.

Adding a robot to mjlearn means writing such a file; `write_quad` can also break it on purpose.
"""

from __future__ import annotations

from pathlib import Path

MASS = 0.5  # kg
ARM = 0.1  # m: rotor offset along x and y
YAW = 0.016  # m: yaw reaction torque per newton of thrust
MAX_THRUST = 4.0  # N per rotor
PHYSICS_DT = 0.002  # s
CONTROL_DT = 0.01  # s

_ROTORS = ((-ARM, -ARM, -YAW), (-ARM, ARM, YAW), (ARM, ARM, -YAW), (ARM, -ARM, YAW))


def quad_xml(
    *,
    joint: str = '<freejoint name="root"/>',
    n_rotors: int = 4,
    imu_site: str = "imu",
    gyro: bool = True,
    control_dt: float = CONTROL_DT,
    timestep: float = PHYSICS_DT,
    gravity: str = "0 0 -9.81",
    hover_height: str | None = None,  # None: left out (mjlearn scales its default to the robot)
    max_thrust: float = MAX_THRUST,
    rotor_xy: tuple[tuple[float, float], ...] | None = None,
    yaw_gears: tuple[float, ...] | None = None,
) -> str:
    """The quad's MJCF; the keywords break one part of it for error tests (rotor positions, yaw gears)."""
    xy = rotor_xy or tuple((x, y) for x, y, _ in _ROTORS)
    gears = yaw_gears or tuple(c for _, _, c in _ROTORS)
    sites = "\n".join(
        f'      <site name="rotor_{i + 1}" pos="{x} {y} 0" size="0.01" group="4"/>'
        for i, (x, y) in enumerate(xy)
    )
    motors = "\n".join(
        f'    <motor name="thrust_{i + 1}" site="rotor_{i + 1}" gear="0 0 1 0 0 {c}" ctrlrange="0 {max_thrust}"/>'
        for i, c in enumerate(gears[:n_rotors])
    )
    gyro_xml = f'<gyro name="gyro" site="{imu_site}"/>' if gyro else ""
    height_xml = "" if hover_height is None else f'<numeric name="hover_height" data="{hover_height}"/>'
    return f"""<mujoco model="bigquad">
  <option timestep="{timestep}" gravity="{gravity}"/>
  <custom>
    <numeric name="control_timestep" data="{control_dt}"/>
    {height_xml}
  </custom>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.5"/>
    <camera name="overview" pos="2 -2 2" xyaxes="0.707 0.707 0 -0.4 0.4 0.82"/>
    <body name="bigquad" pos="0 0 1">
      {joint}
      <inertial pos="0 0 0" mass="{MASS}" diaginertia="2e-3 2e-3 4e-3"/>
      <camera name="track" mode="trackcom" pos="0.8 -0.8 0.5" xyaxes="0.707 0.707 0 -0.4 0.4 0.82"/>
      <geom name="hull" type="box" size="0.05 0.05 0.02" mass="0"/>
      <site name="{imu_site}" size="0.01" group="4"/>
{sites}
    </body>
  </worldbody>
  <actuator>
{motors}
  </actuator>
  <sensor>
    {gyro_xml}
    <accelerometer name="accelerometer" site="{imu_site}"/>
    <framequat name="orientation" objtype="site" objname="{imu_site}"/>
  </sensor>
</mujoco>
"""


def write_quad(directory: Path, name: str = "bigquad.xml", **breakage) -> Path:
    path = Path(directory) / name
    path.write_text(quad_xml(**breakage))
    return path
