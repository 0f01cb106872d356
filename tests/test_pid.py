"""The PID hover controller: eq. (9)'s K vectors, and hover from the task's random start."""

from __future__ import annotations

import numpy as np
import pytest
from rounding import EPS, sum_rounding

from mjlearn import suite
from mjlearn.controllers.pid import PIDController, thrust_patterns
from mjlearn.robots import load_robot
from mjlearn.robots.state import tilt
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder

# Eq. (9) as printed. The paper's "pitch" pattern torques about body x, which is roll in the ZYX
# convention used here (and vice versa): see the docstring of mjlearn.controllers.pid.
EQ9 = {"z": (1, 1, 1, 1), "roll": (1, -1, -1, 1), "pitch": (1, 1, -1, -1)}  # keyed by our axis names

# robot -> (seconds, max |altitude error| m, max tilt rad); measured over seeds 0-2: Crazyflie
# 0.109 m and 0.095 rad, Ionocraft 0.011 m and 0.038 rad.
HOVER_BOUNDS = {"crazyflie": (10.0, 0.15, 0.12), "ionocraft": (2.0, 0.02, 0.05)}


def _condition(mixer: np.ndarray) -> float:
    """Condition number of the mixer on its range (the Ionocraft's zero yaw row left out), which
    scales the pseudo-inverse's rounding: a few eps times it, relative to the K vectors' unit peak."""
    singular = np.linalg.svd(mixer, compute_uv=False)
    singular = singular[singular > max(mixer.shape) * EPS * singular[0]]  # numpy pinv's cut-off
    return float(singular[0] / singular[-1])


@pytest.mark.parametrize("name", ["crazyflie", "ionocraft"])
def test_k_vectors_are_eq9_up_to_sign_and_scale(name: str) -> None:
    robot = load_robot(name)
    patterns = thrust_patterns(robot)
    atol = sum_rounding(_condition(robot.mixer), terms=robot.mixer.size)  # unit-peak entries
    for axis, expected in EQ9.items():
        pattern = patterns[axis]
        np.testing.assert_allclose(pattern / pattern[0], expected, rtol=0, atol=atol)


def test_k_vectors_move_one_wrench_component_each() -> None:
    robot = load_robot("crazyflie")
    patterns = thrust_patterns(robot)
    rows = {"z": 0, "yaw": 1, "pitch": 2, "roll": 3}  # [T_z, tau_z, tau_y, tau_x]
    for axis, row in rows.items():
        wrench = robot.mixer @ patterns[axis]
        assert wrench[row] != 0.0
        # M pinv(M) is the identity to n eps cond(M) of the terms |M| |k| of each row's sum
        magnitude = _condition(robot.mixer) * np.abs(robot.mixer) @ np.abs(patterns[axis])
        atol = sum_rounding(np.delete(magnitude, row), terms=len(patterns[axis]))
        np.testing.assert_allclose(np.delete(wrench, row), 0.0, atol=atol)


def test_ionocraft_pid_has_no_yaw_loop() -> None:
    assert "yaw" not in PIDController(load_robot("ionocraft")).gains
    assert "yaw" in PIDController(load_robot("crazyflie")).gains


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", sorted(HOVER_BOUNDS))
def test_pid_holds_hover_from_the_random_start(name: str, seed: int) -> None:
    seconds, max_altitude_error, max_tilt = HOVER_BOUNDS[name]
    env = suite.load(name, "hover", task_kwargs={"random": seed})
    recorder = Recorder()
    controller = PIDController(env.task.robot, target=env.task.target)
    record = run_episode(env, controller, [recorder], seconds=seconds)
    states = recorder.dataset().states
    assert record.end_reason == "time_limit" and record.seconds == pytest.approx(seconds)
    assert np.abs(states[:, 2] - env.task.target[2]).max() < max_altitude_error
    assert tilt(states[:, 6:9]).max() < max_tilt
    assert record.clipped_actions == 0
