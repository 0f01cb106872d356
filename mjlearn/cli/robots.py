"""`mjlearn robots`: the robots and the numbers derived from their compiled MJCF."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from mjlearn.robots import WRENCH_NAMES, Robot, available_robots, load_robot
from mjlearn.robots.params import REALISM_KEYS
from mjlearn.robots.settings import robot_settings
from mjlearn.suite.objectives import hover_weights

HELP = (
    "list robots with their derived mass, hover thrust, timesteps, thrust-to-wrench mixer and every "
    "setting, derived or read from the file"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "paths", nargs="*", metavar="PATH.xml", help="MJCF files to describe (default: every shipped robot)"
    )


def describe(robot: Robot) -> list[str]:
    """Lines describing one robot: a summary, the mixer's rows, its parameters, any completion and a
    narrowed start spread, then its settings."""
    yaw = "yes" if robot.has_yaw_authority else f"no ({robot.yaw_authority_reason})"
    thrusts = np.all(robot.mixer[0] == 1.0)  # four rotors: every command is a thrust in newtons
    if thrusts:
        hover = robot.hover_thrust[0]
        commands = (
            f"hover thrust {hover * 1e3:.6g} mN per actuator "
            f"(range {robot.ctrl_low[0] * 1e3:.6g}..{robot.ctrl_high[0] * 1e3:.6g} mN)"
        )
    else:
        commands = "hover command " + ", ".join(
            f"{name} {h:.6g} ({lo:.4g}..{hi:.4g})"
            for name, h, lo, hi in zip(robot.actuators, robot.hover_thrust, robot.ctrl_low, robot.ctrl_high)
        )
    lines = [
        f"{robot.name}: mass {robot.mass * 1e3:.4g} g, {commands}, physics {robot.physics_dt * 1e3:.4g} ms, "
        f"control {robot.control_dt * 1e3:.4g} ms, yaw authority: {yaw}",
        f"  mixer (per {'N' if thrusts else 'unit'} of {', '.join(robot.actuators)}):",
    ]
    for name, row in zip(WRENCH_NAMES, robot.mixer, strict=True):
        cells = "".join(f"{v:>10.4g}" for v in np.where(row == 0.0, 0.0, row))  # no "-0"
        lines.append(f"    {name:<5}  {cells}")
    ideal = "none (ideal: no motor lag, latency, IMU rate, sensor noise or randomisation)"
    lines.append(f"  realism: {ideal if robot.is_ideal else realism_summary(robot)}")
    scaled = [name for name in robot.defaulted if name not in REALISM_KEYS]  # left-out realism is off
    if scaled:
        lines.append(f"  not in the file, scaled to its size ({robot.size * 100:.3g} cm) and mass:")
        lines += [f"    {name:<20} {' '.join(f'{v:.4g}' for v in robot.params[name])}" for name in scaled]
    lines += [f"  completed: {note}" for note in robot.notes]
    if robot.start_spread:
        lines.append(f"  start spread: {robot.start_spread}")
    return lines + settings_lines(robot)


def settings_lines(robot: Robot) -> list[str]:
    """Each derived setting (mjlearn.robots.settings) with its value and source, then the MPC's cost
    weights (derived from the robot's length and hover thrust by objectives.hover_weights)."""
    entries = robot_settings(robot).entries
    width = max(len(s.name) for s in entries)
    lines = ["  settings (derived from the compiled model, or read from the file's <custom>):"]
    for entry in entries:
        value = f"{entry.value:.4g}" if isinstance(entry.value, float) else str(entry.value).lower()
        lines.append(f"    {entry.name:<{width}}  {value} {entry.unit}".rstrip() + f"  {entry.source}")
    weights = hover_weights(robot)
    cells = ", ".join(f"{f.name} {getattr(weights, f.name):.4g}" for f in dataclasses.fields(weights))
    lines.append(
        f"  MPC cost weights: {cells}  derived (objectives.hover_weights: length_scale, hover thrust)"
    )
    return lines


def realism_summary(robot: Robot) -> str:
    """One line: motor lag, latency, IMU rate and the per-episode randomisation ranges."""
    p = robot.params
    tau = ", ".join(sorted({f"{t * 1e3:.3g}" for t in robot.motor_tau}))
    rate = robot.param("imu_rate")
    ranges = ", ".join(
        f"{key.removesuffix('_range')} {low * 100:+.3g}..{high * 100:+.3g} %"
        for key in ("mass_range", "inertia_range", "thrust_gain_range", "motor_tau_range")
        for low, high in [p[key]]
        if low or high
    )
    return (
        f"motor lag tau {tau} ms, latency {robot.control_latency} control step(s), "
        f"IMU {f'{rate:g} Hz' if rate else 'every control step'}, randomised per episode: {ranges or 'nothing'}"
    )


def main(args: argparse.Namespace) -> int:
    robots = [load_robot(target) for target in (args.paths or available_robots())]  # all errors first
    for robot in robots:
        print("\n".join(describe(robot)))
    return 0
