"""The track task: references, the controllers that follow them, the MPC objective's moving target."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from rounding import EPS, sum_rounding

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ConfigError
from mjlearn.evaluation import flight_metrics
from mjlearn.robots import load_robot
from mjlearn.robots.state import euler_to_quat
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.suite.objectives import make_objective
from mjlearn.suite.references import REFERENCES, Reference, feedforward, make_reference, tilt_setpoints


@pytest.fixture(scope="module")
def crazyflie():
    return load_robot("crazyflie")


@pytest.mark.parametrize("name", REFERENCES)
def test_a_reference_starts_at_rest_and_its_velocity_is_its_positions_derivative(name) -> None:
    reference = Reference(name, size=1.0, period=8.0, center=(0.0, 0.0, 1.0))
    _, velocity, acceleration = reference.sample(0.0)
    assert np.all(velocity == 0.0)
    if name == "step":
        return
    times, h = np.linspace(0.3, 11.7, 40), 1e-5
    numeric = (reference.position(times + h) - reference.position(times - h)) / (2 * h)
    # central differences: truncation h^2 |p'''| / 6 (|p'''| <= (2 pi / 8)^3 x 2 x size) plus rounding
    bound = h**2 * 2.0 * (2 * math.pi / 8.0) ** 3 + 4 * EPS * 2.0 / h
    corners = name == "square"  # its velocity jumps at the corners: compare away from them
    phase = np.mod((times - 1.0) / 2.0, 1.0)  # progress s = t - tau / 2, one side per 2 s
    keep = (phase > 1e-3) & (phase < 1 - 1e-3) if corners else np.ones(times.size, bool)
    assert np.abs(numeric - reference.sample(times)[1])[keep].max() <= bound


def test_the_default_figure8_is_1_m_wide_with_an_8_s_period_on_the_crazyflie(crazyflie) -> None:
    reference = make_reference("figure8", crazyflie)
    reach = reference.reach()
    assert reach[0] == pytest.approx(0.5, rel=0.01) and reach[1] == pytest.approx(0.25, rel=0.01)
    assert reference.period == pytest.approx(8.0, rel=0.01) and reach[2] == 0.0


def test_a_reference_leaving_the_flight_box_is_refused(crazyflie) -> None:
    box = crazyflie.params["flight_box"][0]
    with pytest.raises(ConfigError, match="flight box"):
        make_reference("circle", crazyflie, size=2 * box)
    with pytest.raises(ConfigError, match="flight box"):
        suite.load("crazyflie", "track", task_kwargs={"reference": "square", "size": 2 * box})


def test_run_refuses_a_reference_leaving_the_box_in_one_line_before_any_work(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    argv = ["run", "--robot", "crazyflie", "--task", "track", "--task-option", "size=5"]
    code = main([*argv, "--controller", "pid", "--model", "oracle", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "flight box" in err and not out.exists()


def test_feedforward_is_exact_for_a_quadratic_path() -> None:
    dt, t = 0.02, 0.02 * np.arange(6)
    p0, v0, a0 = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.2]), np.array([2.0, -1.0, 0.4])
    points = p0 + v0 * t[:, None] + 0.5 * a0 * t[:, None] ** 2
    position, velocity, acceleration = feedforward(points, dt)
    assert np.allclose(position, p0, rtol=0, atol=4 * EPS * 2)
    # differences of O(1) values over dt and dt^2: rounding of a few eps / dt^k
    assert np.allclose(velocity, v0, rtol=0, atol=20 * EPS * 2 / dt)
    assert np.allclose(acceleration, a0, rtol=0, atol=40 * EPS * 2 / dt**2)


def test_tilt_setpoints_point_the_thrust_along_the_wanted_acceleration_plus_gravity() -> None:
    from mjlearn.robots.state import _rotation_entries

    acceleration, yaw, g = np.array([1.3, -2.1, 0.4]), 0.7, 9.81
    roll, pitch = tilt_setpoints(acceleration, yaw, g)
    body_z = _rotation_entries(euler_to_quat(np.array([roll, pitch, yaw])))[:, 2]
    wanted = np.array([acceleration[0], acceleration[1], g + acceleration[2]])
    assert np.allclose(body_z, wanted / np.linalg.norm(wanted), rtol=0, atol=16 * EPS)


def _fly(robot, controller_name: str, task_kwargs: dict, seconds: float):
    env = suite.load(robot.name, "track", task_kwargs={"random": 1000, **task_kwargs})
    controller = make_controller(controller_name, robot, target=env.task.target)
    recorder = Recorder()
    record = run_episode(env, controller, [recorder], seconds=seconds)
    states, _, actions = recorder.dataset().episode(0)
    return env, record, states, actions


def feedback_only_error(robot, reference: Reference) -> float:
    """Amplitude of the error a position loop at the position PID's natural frequency and damping leaves
    on a circle without acceleration feedforward: r Omega^2 / |omega^2 - Omega^2 + 2 j zeta omega Omega|."""
    from mjlearn.controllers.position_pid import OUTER_RATIO, PositionPIDController

    pid = PositionPIDController(robot)
    omega, zeta = OUTER_RATIO * pid.attitude_frequency(), pid.config.damping
    rate = 2 * math.pi / reference.period
    return 0.5 * reference.size * rate**2 / abs(complex(omega**2 - rate**2, 2 * zeta * omega * rate))


@pytest.mark.parametrize("controller", ["position-pid", "lqr"])
def test_position_pid_and_lqr_track_a_circle_on_the_ideal_crazyflie(crazyflie, controller) -> None:
    """Settled (after the ramp and a second), the error is within half of what a feedback-only
    position loop of the PID's bandwidth would leave: the feedforward does its part."""
    env, record, states, actions = _fly(crazyflie, controller, {"reference": "circle"}, seconds=6.0)
    reference = env.task.reference
    path = env.task.metric_inputs(len(states))["reference"]
    times = crazyflie.control_dt * np.arange(len(states))
    settled = times >= reference.period / 4 + 1.0
    error = np.linalg.norm(states[:, 0:3] - path, axis=1)
    bound = 0.5 * feedback_only_error(crazyflie, reference)
    assert record.end_reason == "time_limit"
    assert np.sqrt(np.mean(error[settled] ** 2)) <= bound
    metrics = flight_metrics(
        crazyflie, "track", states, record, env.task.target, 6.0, actions, reference=path
    )
    assert metrics["tracking_rms_m"] == pytest.approx(np.sqrt(np.mean(error**2)), rel=1e-12)
    assert metrics["success"] is (metrics["tracking_max_m"] <= crazyflie.param("hover_bound"))


def test_the_hover_pid_does_not_track(crazyflie) -> None:
    """The same bound fails for the attitude-and-altitude PID, which holds no x-y position."""
    env, _, states, _ = _fly(crazyflie, "pid", {"reference": "circle"}, seconds=6.0)
    error = np.linalg.norm(states[:, 0:3] - env.task.metric_inputs(len(states))["reference"], axis=1)
    assert np.sqrt(np.mean(error**2)) > 0.5 * feedback_only_error(crazyflie, env.task.reference)


def test_the_observation_holds_the_reference_ahead_and_relative_to_the_robot(crazyflie) -> None:
    env = suite.load("crazyflie", "track", task_kwargs={"random": 3, "reference": "square"})
    observation = env.reset().observation
    points = observation["reference"]
    expected = env.task.reference.points(0.0, len(points), crazyflie.control_dt)
    assert points.shape == (env.task.points + 1, 3) and np.array_equal(points, expected)
    assert np.array_equal(observation["reference_offset"], points - observation["state"][0:3])
    start = env.task.initial_state()[0:3] - env.task.reference.position(0.0)
    assert np.linalg.norm(start) <= crazyflie.param("hover_bound")  # starts near the reference's start


def test_the_objective_costs_each_step_against_the_target_at_that_step(crazyflie) -> None:
    """relative_cost with a target = the sum over steps of the hover cost with that step's point as
    its target (and the terminal cost at the last one), and following None restores the hover cost."""
    objective = make_objective("track", crazyflie, None).with_terminal(0.5 * np.eye(12))
    rng = np.random.default_rng(0)
    x0 = torch.tensor(crazyflie.hover_state + rng.normal(0, 0.05, 12))
    offsets = torch.tensor(rng.normal(0, 0.01, (5, 15, 12)))
    actions = torch.tensor(crazyflie.hover_thrust + rng.normal(0, 0.01, (5, 15, 4)))
    hover_cost = objective.relative_cost(x0, offsets, actions)
    points = crazyflie.hover_position + np.c_[np.linspace(0, 0.3, 31), np.linspace(0, -0.2, 31), np.zeros(31)]
    objective.follow(points)
    expected = sum(
        make_objective("hover", crazyflie, None, target=points[t + 1]).per_step(
            (x0 + offsets)[:, t : t + 1], actions[:, t : t + 1]
        )[:, 0]
        for t in range(15)
    )
    last = make_objective("hover", crazyflie, None, target=points[15]).with_terminal(0.5 * np.eye(12))
    expected = expected + last.terminal_cost(x0 + offsets)
    cost = objective.relative_cost(x0, offsets, actions)
    bound = sum_rounding(expected, 16 * 16 * 4)
    assert torch.allclose(cost, expected, rtol=0, atol=bound)
    assert torch.allclose(objective(x0 + offsets, actions), expected, rtol=0, atol=bound)
    objective.follow(None)
    assert torch.equal(objective.relative_cost(x0, offsets, actions), hover_cost)


def test_a_target_moving_with_velocity_costs_a_robot_moving_with_it_less(crazyflie) -> None:
    """With the points' spacing the velocities follow the target's too: a robot already moving along
    with the reference pays no velocity cost."""
    objective = make_objective("track", crazyflie, None)
    speed, dt = 0.4, crazyflie.control_dt
    points = crazyflie.hover_position + np.c_[speed * dt * np.arange(16), np.zeros((16, 2))]
    x0 = torch.tensor(crazyflie.hover_state)
    moving = torch.zeros(1, 15, 12, dtype=torch.float64)
    moving[0, :, 0] = speed * dt * torch.arange(1, 16)
    moving[0, :, 3] = speed
    hover = torch.tensor(np.tile(crazyflie.hover_thrust, (1, 15, 1)))
    objective.follow(points)  # without the spacing: the velocity is costed from zero
    unfollowed = float(objective.relative_cost(x0, moving, hover))
    objective.follow(points, dt, yaw=0.0)
    # what is left is the rounding of sum w (s + e)^2 = sum w s^2 + 2 w s e + w e^2 with s = -e: terms
    # of the size of the unfollowed cost, four per step and column
    bound = sum_rounding(4 * unfollowed, 16 * 16)
    assert float(objective.relative_cost(x0, moving, hover)) <= bound < unfollowed


def test_the_mpc_follows_the_observations_reference_and_forgets_it_on_reset(crazyflie) -> None:
    from mjlearn.experiments.config import RunConfig
    from mjlearn.mpc.build import make_mpc

    config = RunConfig(
        robot="crazyflie", task="track", model="oracle", planner_options=(("samples", 8), ("horizon", 4))
    ).resolve()
    mpc = make_mpc(config, crazyflie, None, torch.device("cpu"))
    env = suite.load("crazyflie", "track", task_kwargs={"random": 1})
    observation = dict(env.reset().observation)
    observation["measured"] = observation["state"]
    mpc.act(observation)
    assert np.array_equal(mpc.objective.target, observation["reference"])
    mpc.reset()
    assert mpc.objective.target is None


def test_the_ionocraft_tracks_position_without_yaw() -> None:
    ionocraft = load_robot("ionocraft")
    env, record, states, _ = _fly(ionocraft, "position-pid", {"reference": "circle"}, seconds=2.0)
    error = np.linalg.norm(states[:, 0:3] - env.task.metric_inputs(len(states))["reference"], axis=1)
    assert record.end_reason == "time_limit" and not ionocraft.has_yaw_authority
    assert error.max() <= ionocraft.param("hover_bound")


def test_gym_registers_track_and_disturb_and_the_dense_reward_follows_the_reference(crazyflie) -> None:
    import gymnasium

    from mjlearn.gym import env_id
    from mjlearn.gym.rewards import DenseReward
    from mjlearn.robots import available_robots

    for robot in available_robots():
        for task in ("track", "disturb"):
            assert {env_id(robot, task), env_id(robot, task, normalized=True)} <= set(gymnasium.registry)
    reference = make_reference("circle", crazyflie)
    dense = DenseReward(crazyflie, "track", crazyflie.hover_position)
    position, velocity, _ = reference.sample(5.0)
    on_reference = crazyflie.hover_state.copy()
    on_reference[0:3], on_reference[3:6] = position, velocity  # at yaw 0: body = world velocity
    away = dense.cost(on_reference, crazyflie.hover_thrust)  # measured from the fixed target
    dense.follow(reference, 5.0, on_reference)
    # central differences of the points leave a velocity error of O(dt^2 |p'''|): its weighted square
    velocity_error = crazyflie.control_dt**2 * 0.5 * reference.size * (2 * math.pi / reference.period) ** 3
    assert (
        dense.cost(on_reference, crazyflie.hover_thrust)
        <= 3 * velocity_error**2 + sum_rounding(away, 64)
        < away
    )
