"""Completing third-party MJCF (MuJoCo Menagerie's quadrotors) into mjlearn robots, via `mujoco.MjSpec`.

A file is used as it is, physics unchanged; only what mjlearn reads and MuJoCo's dynamics never see is
added or renamed, each change recorded in `Completion.notes` (`mjlearn robots` prints them):
- the IMU: the site named `imu`, else the site the file's gyro sits on, else a new `imu` site at the
  free body's frame origin (the point the 12-state describes);
- its sensors found by type on that site whatever their names (Menagerie's X2: `body_gyro`,
  `body_linacc`, `body_quat`) and given mjlearn's names (`gyro`, `accelerometer`, `orientation`);
  missing ones are added;
- a `track` camera following the body, scaled to its size, when the file has none of that name.
Sites, sensors and cameras are massless and exert nothing: a rollout of the completed model equals one
of the file's own model bit for bit (tests check it).

MuJoCo's warnings while parsing and compiling ("XML contains a 'NaN'") are collected in
`Completion.warnings` rather than printed: a bad number is refused later in one line naming its field
(robots.checks), and a robot that loads re-issues them as Python warnings.
"""

from __future__ import annotations

import copy
import functools
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import mujoco

from mjlearn.errors import RobotSpecError
from mjlearn.robots.params import robot_size

IMU_SITE = "imu"
TRACK_CAMERA = "track"
# sensor kind -> (MuJoCo type, the name mjlearn reads it by)
IMU_SENSOR_TYPES = {
    "gyro": (mujoco.mjtSensor.mjSENS_GYRO, "gyro"),
    "accelerometer": (mujoco.mjtSensor.mjSENS_ACCELEROMETER, "accelerometer"),
    "framequat": (mujoco.mjtSensor.mjSENS_FRAMEQUAT, "orientation"),
}
_SITE = mujoco.mjtObj.mjOBJ_SITE
_WARNING_HANDLER = threading.RLock()


@dataclass(frozen=True, eq=False)
class Completion:
    """A robot's MJCF as mjlearn uses it: the file's spec plus what was added or renamed. The spec is
    final once completed: it is compiled once, and every model after is a copy of that one."""

    spec: mujoco.MjSpec  # the completed spec: final (edits after the first compile are not seen)
    notes: tuple[str, ...]  # what was added or renamed, in words
    warnings: tuple[str, ...] = ()  # MuJoCo's warnings on the file, collected instead of printed

    def compile(self) -> mujoco.MjModel:
        """A fresh model of the spec: a copy of its one compilation (~10x cheaper than compiling again,
        and every environment builds one). Raises RobotSpecError with MuJoCo's message when the spec
        does not compile."""
        return copy.copy(self._compiled)

    @functools.cached_property
    def _compiled(self) -> mujoco.MjModel:
        try:
            with mujoco_warnings():  # the file's own again, already in `warnings`
                return self.spec.compile()
        except ValueError as error:
            raise RobotSpecError(f"MJCF does not compile: {' '.join(str(error).split())}") from None


def complete(path: Path) -> Completion:
    """The file's spec with an IMU site, IMU sensors and a tracking camera, added where missing.

    Raises RobotSpecError when the file does not parse or has no single free joint.
    """
    with mujoco_warnings() as warnings:
        try:
            spec = mujoco.MjSpec.from_file(str(path))
            spec.compile()  # the file's own errors first, in MuJoCo's words
        except ValueError as error:
            message = " ".join(str(error).split())
            raise RobotSpecError(f"MJCF file {path.name!r} does not compile: {message}") from None
        notes = _completed(spec, path)
    return Completion(spec=spec, notes=notes, warnings=tuple(dict.fromkeys(warnings)))


@contextmanager
def mujoco_warnings() -> Iterator[list[str]]:
    """MuJoCo's warnings inside the block, collected into the list it yields instead of printed on
    stderr (MuJoCo's own handler is restored after)."""
    caught: list[str] = []
    with _WARNING_HANDLER:  # one process-wide handler: threads loading robots take turns
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(caught.append)
        try:
            yield caught
        finally:
            mujoco.set_mju_user_warning(previous)


def _completed(spec: mujoco.MjSpec, path: Path) -> tuple[str, ...]:
    """Complete the spec in place; the notes saying what was added or renamed."""
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise RobotSpecError(
            f"{path.name}: expected exactly one free joint (<freejoint/>) making the robot's body "
            f"free-floating, found {len(free)}: a flying robot needs one"
        )
    body = free[0].parent
    notes: list[str] = []
    site = _imu_site(spec, body, notes)
    _imu_sensors(spec, site, path, notes)
    _track_camera(spec, body, notes)
    return tuple(notes)


def _imu_site(spec: mujoco.MjSpec, body, notes: list[str]):
    """The IMU site: `imu`, else the gyro's site (renamed `imu`), else a new one at the body origin."""
    named = spec.site(IMU_SITE)
    if named is not None:
        return named
    gyro_type = IMU_SENSOR_TYPES["gyro"][0]
    carriers = [s.objname for s in spec.sensors if s.type == gyro_type and s.objtype == _SITE]
    if carriers:
        site = spec.site(carriers[0])
        old = site.name
        site.name = IMU_SITE
        for sensor in spec.sensors:
            if sensor.objtype == _SITE and sensor.objname == old:
                sensor.objname = IMU_SITE
        notes.append(f"IMU site {old!r} (it carries the gyro) renamed {IMU_SITE!r}")
        return site
    site = body.add_site(name=IMU_SITE, pos=[0.0, 0.0, 0.0], size=[0.002, 0.002, 0.002], group=4)
    notes.append(f"added an IMU site {IMU_SITE!r} at the origin of body {body.name!r}")
    return site


def _imu_sensors(spec: mujoco.MjSpec, site, path: Path, notes: list[str]) -> None:
    """Gyro, accelerometer and framequat on the IMU site, found by type and named as mjlearn reads them."""
    for kind, (sensor_type, name) in IMU_SENSOR_TYPES.items():
        found = [
            s for s in spec.sensors if s.type == sensor_type and s.objtype == _SITE and s.objname == site.name
        ]
        if found:
            sensor = found[0]
            if sensor.name != name:
                clash = spec.sensor(name)
                if clash is not None:
                    raise RobotSpecError(
                        f"{path.name}: the {kind} on site {site.name!r} is {sensor.name!r}, but another "
                        f"sensor is named {name!r}, the name mjlearn reads the {kind} by"
                    )
                notes.append(f"{kind} sensor {sensor.name!r} on the IMU site read as {name!r}")
                sensor.name = name
            continue
        if spec.sensor(name) is not None:
            raise RobotSpecError(
                f"{path.name}: sensor {name!r} is not a {kind} on the {site.name!r} site; mjlearn reads "
                f"the IMU's {kind} by that name"
            )
        spec.add_sensor(name=name, type=sensor_type, objtype=_SITE, objname=site.name)
        notes.append(f"added {'an' if kind[0] in 'aeiou' else 'a'} {kind} sensor {name!r} on the IMU site")


def _track_camera(spec: mujoco.MjSpec, body, notes: list[str]) -> None:
    """A camera following the body from behind and above, a few robot sizes away (as the shipped ones)."""
    if spec.camera(TRACK_CAMERA) is not None:
        return
    model = spec.compile()
    distance = 5.0 * robot_size(model, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body.name))
    body.add_camera(
        name=TRACK_CAMERA,
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        pos=[distance, -distance, 0.72 * distance],
        xyaxes=[0.707, 0.707, 0.0, -0.38, 0.38, 0.84],
        fovy=45.0,
    )
    notes.append(f"added a camera {TRACK_CAMERA!r} following body {body.name!r}")
