"""The task's start spread narrows where a robot's roll and pitch authority cannot recover it
(mjlearn.robots.start_spread), checked against the physics: the least peak any command sequence reaches
from the worst 3-sigma start, a linear program over the small-angle chain of scripts/hover_feasibility.py."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
from rounding import EPS

from mjlearn.robots import load_robot
from mjlearn.robots.params import read_params, scaled_defaults
from mjlearn.robots.start_spread import (
    MAX_DIFFICULTY,
    START_NOISES,
    start_difficulty,
    tilt_authority,
)

TESTS = Path(__file__).resolve().parent
CF2 = TESTS / "menagerie" / "cf2.xml"
FEASIBILITY = runpy.run_path(str(TESTS.parent / "scripts" / "hover_feasibility.py"))


def _authority(robot) -> float:
    headroom = np.minimum(robot.hover_thrust - robot.ctrl_low, robot.ctrl_high - robot.hover_thrust)
    return tilt_authority(robot.mixer, headroom, robot.inertia)


def _worst_peak(robot, spread: np.ndarray) -> float:
    """The least peak |x| from the 3-sigma start whose velocity, tilt and rate all push one way."""
    alpha = _authority(robot)
    start = np.r_[0.0, 3.0 * spread][None, :]  # [x, v, theta, omega]
    steps = round(4.0 / robot.control_dt)
    return float(FEASIBILITY["least_peaks"](alpha, robot.gravity, robot.control_dt, steps, start)[0])


def test_a_weak_airframe_gets_starts_it_can_recover_and_the_crazyflie_keeps_its_own() -> None:
    cf2 = load_robot(CF2)
    scaled = scaled_defaults(cf2.size, cf2.mass * cf2.gravity)
    original = np.array([scaled[k][0] for k in START_NOISES])
    narrowed = np.array([cf2.param(k) for k in START_NOISES])
    assert "narrowed" in cf2.start_spread and np.all(narrowed < original)
    assert abs(start_difficulty(cf2.params, cf2.gravity, _authority(cf2)) - MAX_DIFFICULTY) <= 64 * EPS
    bound = cf2.param("hover_bound")
    assert _worst_peak(cf2, original) > bound > _worst_peak(cf2, narrowed)  # what no controller could do
    crazyflie = load_robot("crazyflie")
    assert crazyflie.start_spread == ""
    assert start_difficulty(crazyflie.params, crazyflie.gravity, _authority(crazyflie)) < MAX_DIFFICULTY


def test_a_start_noise_the_file_sets_is_kept(tmp_path) -> None:
    text = CF2.read_text()
    custom = '<custom><numeric name="init_angle_noise" data="0.05"/></custom>'
    path = tmp_path / "cf2_set.xml"
    path.write_text(text.replace("</mujoco>", f"{custom}\n</mujoco>", 1))
    robot = load_robot(path)
    assert robot.param("init_angle_noise") == 0.05
    assert "init_angle_noise" not in robot.start_spread and "init_rate_noise" in robot.start_spread
    model_params = read_params(robot.model(), scaled_defaults(robot.size, robot.mass * robot.gravity))
    assert robot.param("init_rate_noise") < model_params["init_rate_noise"][0]
