"""The LQR baseline: gains from MuJoCo's linearisation stabilise the closed loop (eigenvalues computed),
the Ionocraft's unactuated yaw is left out explicitly, both robots hover for their full flight, a
model's drift is hovered away by the offset-free estimate, and `run`/`rollout` fly it by name."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from rounding import EPS, sum_rounding
from toy_dynamics import HoverLinearModel

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.lqr import (
    HoverModel,
    LQRConfig,
    LQRController,
    design_states,
    lqr_gain,
    lqr_weights,
    terminal_matrix,
)
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.config import RunConfig
from mjlearn.mpc.dynamics import make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.linearize import hover_linearization
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.suite.objectives import hover_weights, make_objective

ROBOTS = ("crazyflie", "ionocraft")
YAW = [STATE_NAMES.index("yaw"), STATE_NAMES.index("wz")]


def _fly(robot, controller, seconds, seed=0):
    env = suite.load(robot.name, "hover", task_kwargs={"random": seed})
    recorder = Recorder()
    record = run_episode(env, controller, [recorder], seconds=seconds)
    flown = recorder.dataset()
    states = flown.states
    metrics = flight_metrics(robot, "hover", states, record, env.task.target, seconds, flown.actions)
    return metrics, states[:, :3] - env.task.target  # position offsets from the target


def test_a_lagged_robots_lqr_is_designed_on_its_motors_and_pipeline_which_the_12_state_lacks():
    """crazyflie_real: four motor activations and one control step of latency (four pending commands);
    the 12-state pair alone has no stabilising LQR, the full one closes inside the unit circle."""
    robot = load_robot("crazyflie_real")
    lin = hover_linearization(robot)
    assert (lin.lagged, lin.latency, lin.internal) == (4, 1, 8)
    assert np.all(lin.B[:12] == 0) and np.array_equal(lin.B[-4:], np.eye(4))  # a command acts a step late
    alone = HoverModel(lin.A[:12, :12], lin.B[:12], np.zeros(12), lin.action, "12-state")
    with pytest.raises(ConfigError, match="not stabilisable"):
        lqr_gain(robot, alone)
    gain = lqr_gain(robot, HoverModel.from_linearization(lin))
    closed = lin.A[np.ix_(gain.design, gain.design)] - lin.B[gain.design] @ gain.K[:, gain.design]
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0
    assert terminal_matrix(robot, HoverModel.from_linearization(lin)).shape == (12, 12)


@pytest.mark.parametrize("name", ROBOTS)
def test_gains_from_mujocos_linearisation_put_every_designed_eigenvalue_inside_the_unit_circle(name):
    robot = load_robot(name)
    lin = hover_linearization(robot)
    gain = lqr_gain(robot, HoverModel.from_linearization(lin))
    design = design_states(robot)
    closed = lin.A[np.ix_(design, design)] - lin.B[design] @ gain.K[:, design]
    radius = np.abs(np.linalg.eigvals(closed)).max()  # computed here, from the linearisation itself
    assert radius < 1.0 and radius == pytest.approx(gain.spectral_radius, abs=1e-9)
    q, r = lqr_weights(robot)
    weights = hover_weights(robot)
    # Bryson's rule at a 45-degree tilt limit is the hover cost's scaling (each a few roundings apart)
    assert q[0] == 1.0
    assert q[3] == pytest.approx(weights.velocity, rel=8 * EPS) and q[6] == pytest.approx(
        weights.angle, rel=8 * EPS
    )
    headroom = np.minimum(robot.hover_thrust - robot.ctrl_low, robot.ctrl_high - robot.hover_thrust)
    np.testing.assert_allclose(r, (robot.param("length_scale") / headroom) ** 2, rtol=8 * EPS)
    assert np.array_equal(gain.r, r)  # its commands from the task's starts fit: no weight raised


def test_the_ionocrafts_unactuated_yaw_mode_is_left_out_of_the_design():
    robot = load_robot("ionocraft")
    lin = hover_linearization(robot)
    # PBH test: at eigenvalue 1, [A - I, B] loses rank: yaw and yaw rate cannot be moved by any thrust
    # (numpy's default cut-off, n eps of the largest singular value, is rounding; the next is 1e-3)
    assert np.linalg.matrix_rank(np.hstack([lin.A - np.eye(12), lin.B])) < 12
    assert not set(YAW) & set(design_states(robot)) and len(design_states(robot)) == 10
    gain = lqr_gain(robot, HoverModel.from_linearization(lin))
    np.testing.assert_array_equal(gain.K[:, YAW], 0.0)
    full = np.abs(np.linalg.eigvals(lin.A - lin.B @ gain.K))
    assert np.sum(np.isclose(full, 1.0, atol=1e-9)) == 2 and np.sort(full)[-3] < 1.0  # only yaw stays put
    assert set(design_states(load_robot("crazyflie"))) == set(range(12))


@pytest.mark.parametrize("name, rms_cm", [("crazyflie", 2.0), ("ionocraft", 0.2)])
def test_lqr_hovers_both_robots_for_the_full_flight(name, rms_cm):
    robot = load_robot(name)
    seconds = robot.param("episode_seconds")
    env = suite.load(name, "hover", task_kwargs={"random": 0})
    controller = make_controller("lqr", robot, target=env.task.target)
    metrics, offsets = _fly(robot, controller, seconds)
    assert metrics["success"] and metrics["seconds_aloft"] == pytest.approx(seconds)
    assert metrics["pos_rms_m"] * 100 < rms_cm and metrics["clipped_actions"] == 0
    assert np.linalg.norm(offsets[-1]) < 0.05 * robot.param("length_scale")  # settled on the target


def test_offset_free_lqr_removes_the_offset_a_wrong_drift_leaves():
    robot = load_robot("crazyflie")
    lin = hover_linearization(robot)
    drift = np.zeros(12)
    drift[[3, 5]] = 0.01, -0.01  # the model believes hover thrust accelerates it forward and down
    wrong = HoverModel(lin.A, lin.B, drift, lin.action, "biased")
    plain = LQRController(robot, wrong)
    corrected = LQRController(robot, wrong, config=LQRConfig(offset_window=10))
    _, plain_offsets = _fly(robot, plain, 3.0)
    _, corrected_offsets = _fly(robot, corrected, 3.0)
    assert np.linalg.norm(plain_offsets[-25:].mean(0)) > 0.012  # it hovers where the model does
    assert np.linalg.norm(corrected_offsets[-25:].mean(0)) < 0.002
    np.testing.assert_allclose(corrected.offset[[3, 5]], -drift[[3, 5]], atol=1e-3)


def test_a_fitted_delta_model_is_recentred_on_the_hover_point():
    robot = load_robot("crazyflie")
    lin = hover_linearization(robot)
    a, b = lin.delta_form()
    c = -(a @ lin.state + b @ lin.action)  # the hover point is the fit's equilibrium
    fitted = HoverModel.from_delta_model(a, b, c, robot, lin.state[:3])
    terms = np.abs(a) @ np.abs(lin.state) + np.abs(b) @ np.abs(lin.action)  # A x* + B u* - c cancels
    np.testing.assert_allclose(fitted.drift, 0.0, atol=sum_rounding(terms, terms=2 * (12 + 4)))
    np.testing.assert_allclose(fitted.A, lin.A)
    with pytest.raises(ConfigError, match="12-state"):
        HoverModel.from_delta_model(a[:9, :9], b[:9], c[:9], robot, lin.state[:3])


def test_run_refuses_an_lqr_on_a_nonlinear_model_or_a_partial_state():
    with pytest.raises(ConfigError, match="linear model"):
        RunConfig(controller="lqr", model="mlp")
    with pytest.raises(ConfigError, match="12-state"):
        RunConfig(controller="lqr", model="lstsq", obs="imu")
    with pytest.raises(ConfigError, match="--model oracle"):
        RunConfig(controller="pid", model="mlp")  # the PID flies no model
    with pytest.raises(UnknownNameError, match="controller"):
        RunConfig(controller="lqg")


def test_mjlearn_run_flies_the_lqr_on_the_least_squares_fit(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--robot", "crazyflie", "--controller", "lqr", "--model", "lstsq", "--seconds", "3"]
    code = main([*argv, "--no-video", "--out", str(out)])
    summary = capsys.readouterr().out
    assert code == 0 and summary.startswith("SUCCESS") and "LQR on lstsq" in summary, summary
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == "lqr" and metrics["offset_free"] and metrics["decision_ms_median"] > 0
    assert "mpc_ms_median" not in metrics and metrics["pos_rms_m"] < 0.05


def test_mjlearn_rollout_flies_the_lqr(capsys):
    assert main(["rollout", "--robot", "crazyflie", "--controller", "lqr", "--seconds", "1"]) == 0
    assert "ended by time_limit" in capsys.readouterr().out


def test_finite_differences_of_the_oracle_reproduce_mujocos_linearisation():
    robot = load_robot("crazyflie")
    lin = hover_linearization(robot)
    fd = HoverModel.from_dynamics(make_dynamics("oracle", robot, oracle_threads=1), robot, lin.state[:3])
    np.testing.assert_allclose(fd.A, lin.A, atol=1e-5)
    np.testing.assert_allclose(fd.B, lin.B, atol=1e-5 * np.abs(lin.B).max())
    np.testing.assert_allclose(fd.drift, 0.0, atol=1e-9)  # MuJoCo hovers at the hover thrust
    biased = HoverModel.from_dynamics(
        make_dynamics(HoverLinearModel(robot, np.full(12, 1e-3)), robot), robot, lin.state[:3]
    )
    np.testing.assert_allclose(biased.A, lin.A, atol=1e-9)  # a linear model is recovered exactly,
    # its bias as the drift: differences of states of size |x*| (1 m), a few roundings of it
    np.testing.assert_allclose(biased.drift, 1e-3, rtol=0, atol=sum_rounding(lin.state, terms=4))


def test_the_terminal_cost_is_the_lqr_cost_to_go_in_the_heading_frame():
    robot = load_robot("crazyflie")
    model = HoverModel.from_linearization(hover_linearization(robot))
    matrix = terminal_matrix(robot, model)
    np.testing.assert_allclose(matrix, lqr_gain(robot, model).P, rtol=1e-9, atol=0)
    assert np.all(np.linalg.eigvalsh(matrix) > 0)
    objective = make_objective("hover", robot, None)
    with_terminal = objective.with_terminal(matrix)
    states = torch.zeros(2, 4, 12, dtype=torch.float64)
    states[..., 2] = robot.param("hover_height")
    states[:, -1, 0] = 0.02  # 2 cm forward at the end of the horizon, heading 0 or 90 degrees
    states[1, :, 8] = np.pi / 2
    actions = torch.tensor(robot.hover_thrust).expand(2, 4, 4)
    extra = (with_terminal(states, actions) - objective(states, actions)).numpy()
    ahead, sideways = np.zeros(12), np.zeros(12)
    ahead[0], sideways[[1, 8]] = 0.02, (-0.02, np.pi / 2)  # in the heading frame the 90-degree one is at -y
    np.testing.assert_allclose(extra, [ahead @ matrix @ ahead, sideways @ matrix @ sideways], rtol=1e-9)
    with pytest.raises(ConfigError, match="terminal cost"):
        objective.with_terminal(np.eye(9))
    with pytest.raises(ConfigError, match="symmetric"):
        objective.with_terminal(np.triu(np.ones((12, 12))))


def test_the_lqr_plan_is_its_own_closed_loop_and_a_guided_mpc_flies_it_on_mujoco():
    # The plan's first thrusts are what the LQR applies now, and following the whole plan through
    # MuJoCo from an offset start takes the robot back towards hover as the LQR itself would.
    robot = load_robot("crazyflie")
    lqr = LQRController(robot, HoverModel.from_linearization(hover_linearization(robot)))
    start = np.zeros(12)
    start[[0, 2, 6]] = 0.05, robot.param("hover_height") - 0.03, 0.05
    plan = lqr.plan(start, horizon=25)
    np.testing.assert_allclose(plan[0], lqr.act({"state": start}), rtol=1e-12)
    oracle = make_dynamics("oracle", robot, oracle_threads=1)
    flown = oracle.trajectories(torch.as_tensor(start), torch.as_tensor(plan)[None]).states[0].numpy()
    error = lambda x: np.linalg.norm(x[:3] - [0.0, 0.0, robot.param("hover_height")])  # noqa: E731
    assert error(flown[-1]) < 0.5 * error(start)
    hover = np.zeros(12)
    hover[2] = robot.param("hover_height")
    at_hover = np.tile(robot.hover_thrust, (3, 1))  # u* - K 0 plus the drift's correction, all ~0
    np.testing.assert_allclose(
        lqr.plan(hover, horizon=3), at_hover, rtol=0, atol=sum_rounding(at_hover, terms=16)
    )


def test_run_flies_a_guided_mpc_and_refuses_a_guide_for_shooting(tmp_path, capsys):
    out = tmp_path / "guided"
    flags = ["--robot", "crazyflie", "--model", "oracle", "--seconds", "0.4", "--no-video"]
    assert main(["run", *flags, "--lqr-guide", "--planner-option", "samples=64", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["lqr_guide"] is True and metrics["seconds_aloft"] == pytest.approx(0.4)
    assert json.loads((out / "config.json").read_text())["lqr_guide"] is True
    capsys.readouterr()
    assert main(["run", *flags, "--planner", "shooting", "--lqr-guide", "--out", str(tmp_path / "no")]) != 0
    assert "shooting planner holds one action" in capsys.readouterr().err


def test_a_climb_saturates_the_lqrs_thrusts_which_the_metrics_count_though_nothing_is_clipped() -> None:
    env = suite.load("crazyflie", "hover", task_kwargs={"random": 0})
    robot, target = env.task.robot, env.task.target
    counts = {}
    for climb in (0.0, 0.5):  # hold the target, or climb half a metre at once
        controller = make_controller("lqr", robot, target=target + np.array([0.0, 0.0, climb]))
        recorder = Recorder()
        record = run_episode(env, controller, [recorder], seconds=1.0)
        flown = recorder.dataset()
        metrics = flight_metrics(robot, "hover", flown.states, record, target, 1.0, flown.actions)
        assert metrics["clipped_actions"] == 0  # the LQR keeps its own thrusts inside the range
        counts[climb] = metrics["saturated_actions"]
    assert counts[0.5] >= 3 and counts[0.5] > counts[0.0], counts  # full thrust to climb
    # a planner's full thrust is its float32 bound, rounded just inside the range: saturated all the same
    planner = make_planner("random", robot, samples=2, horizon=5)
    full = planner.clamp(torch.ones(len(flown.actions), 4)).double().numpy()
    assert (full < robot.ctrl_high).all()
    metrics = flight_metrics(robot, "hover", flown.states, record, target, 1.0, full)
    assert metrics["saturated_actions"] == len(full)
