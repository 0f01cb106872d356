"""Exploration controllers: noise scale, ranges, seeding and the registry."""

import numpy as np
import pytest

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn.controllers.pid import PIDController
from mjlearn.controllers.registry import CONTROLLERS, make_controller
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.robots import load_robot

HOVER_OBS = {"state": np.array([0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)}  # the Crazyflie's hover


def test_default_sigma_is_the_robots():
    assert make_controller("random", load_robot("ionocraft")).sigma == pytest.approx(25e-6)  # Table I
    assert make_controller("random", load_robot("crazyflie")).sigma == pytest.approx(0.01)
    assert make_controller("random", load_robot("crazyflie"), sigma=0.02).sigma == 0.02


def test_random_is_hover_plus_gaussian_noise_of_sigma():
    robot = load_robot("ionocraft")
    actions = make_controller("random", robot, seed=1).open_loop(20000)
    assert actions.shape == (20000, 4)
    np.testing.assert_allclose(actions.mean(axis=0), robot.hover_thrust, atol=1e-6)
    np.testing.assert_allclose(actions.std(axis=0), 25e-6, rtol=0.03)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_controller_acts_in_range_and_is_seeded(name):
    robot = load_robot("crazyflie")
    a, b, c = (make_controller(name, robot, sigma=0.1, seed=s) for s in (4, 4, 5))
    for controller in (a, b, c):
        controller.reset()
    runs = [np.stack([ctl.act(HOVER_OBS) for _ in range(50)]) for ctl in (a, b, c)]
    for actions in runs:
        assert actions.shape == (50, 4)
        assert np.all(actions >= robot.ctrl_low) and np.all(actions <= robot.ctrl_high)
    assert np.array_equal(runs[0], runs[1])
    feedback_laws = ("pid", "position-pid", "lqr")  # they draw nothing: every seed acts alike
    assert name in feedback_laws or not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize("name", ["random", "uniform"])
def test_act_draws_what_open_loop_draws(name):
    robot = load_robot("ionocraft")
    one_by_one = make_controller(name, robot, seed=9)
    stepped = np.stack([one_by_one.act(HOVER_OBS) for _ in range(30)])
    assert np.array_equal(stepped, make_controller(name, robot, seed=9).open_loop(30))


def test_uniform_covers_the_actuator_range():
    robot = load_robot("ionocraft")
    actions = make_controller("uniform", robot, seed=0).open_loop(5000)
    np.testing.assert_allclose(actions.min(axis=0), robot.ctrl_low, atol=2e-3 * robot.ctrl_high.max())
    np.testing.assert_allclose(actions.max(axis=0), robot.ctrl_high, atol=2e-3 * robot.ctrl_high.max())
    np.testing.assert_allclose(actions.mean(axis=0), (robot.ctrl_low + robot.ctrl_high) / 2, rtol=0.03)


def test_pid_noise_is_the_pid_plus_noise():
    robot = load_robot("crazyflie")
    noisy = make_controller("pid-noise", robot, sigma=0.005, seed=3)
    pid = PIDController(robot)
    rng = np.random.default_rng(0)
    differences = []
    for _ in range(3000):
        obs = {"state": np.array([0, 0, 1.0, 0, 0, 0, *rng.normal(0, 0.01, 3), 0, 0, 0])}
        differences.append(noisy.act(obs) - pid.act(obs))
    np.testing.assert_allclose(np.std(differences, axis=0), 0.005, rtol=0.05)
    np.testing.assert_allclose(np.mean(differences, axis=0), 0.0, atol=5e-4)


def test_unknown_name_and_negative_sigma_are_refused():
    robot = load_robot("crazyflie")
    with pytest.raises(UnknownNameError, match="did you mean 'random'"):
        make_controller("randon", robot)
    with pytest.raises(ConfigError, match="sigma"):
        make_controller("random", robot, sigma=-0.1)
    with pytest.raises(ConfigError):
        make_controller("pid-noise", robot, sigma=float("nan"))
