"""Offset-free MPC: the disturbance estimate converges to a constant bias injected into a model's
predictions, the corrected dynamics predict the biased system, and MPC on a biased model keeps a
steady position offset that the offset-free MPC removes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from rounding import sum_rounding
from toy_dynamics import HoverLinearModel

from mjlearn import suite
from mjlearn.errors import ConfigError
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics, OffsetEstimate, OffsetFreeDynamics, make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.suite.objectives import make_objective

CRAZYFLIE = load_robot("crazyflie")
BIAS = np.zeros(12)
BIAS[[3, 5]] = 0.005, -0.005  # per control step: the model believes hover thrust pushes it forward, down


def _random_transitions(model, bias, steps, rng, noise=0.0):
    """(x, u, x_next) with x_next from the biased system model + bias (+ measurement noise)."""
    for _ in range(steps):
        x = model.hover_state.numpy() + rng.normal(0, 0.02, 12)
        u = CRAZYFLIE.hover_thrust + rng.normal(0, 0.005, 4)
        nominal = model.predict(torch.tensor(x)[None], torch.tensor(u)[None])[0].numpy()
        yield x, u, nominal + bias + rng.normal(0, noise, 12)


def test_the_estimate_converges_to_a_constant_injected_bias_and_follows_a_change():
    rng = np.random.default_rng(0)
    model = HoverLinearModel(CRAZYFLIE)
    dynamics = OffsetFreeDynamics(model, window=20)
    np.testing.assert_array_equal(dynamics.offset, 0.0)  # nothing seen, nothing corrected
    bias = rng.normal(0, 1e-3, 12)
    for x, u, x_next in _random_transitions(model, bias, 5, rng):
        dynamics.observe_transition(x, u, x_next)
    # the window's mean of differences x_next - prediction, of states of size |x*|: 2 roundings each
    atol = sum_rounding(model.hover_state.numpy(), terms=2 * dynamics.estimate.window)
    np.testing.assert_allclose(dynamics.offset, bias, rtol=0, atol=atol)
    for x, u, x_next in _random_transitions(model, 2 * bias, 20, rng):  # the bias doubles
        dynamics.observe_transition(x, u, x_next)
    # a full window later: the new one
    np.testing.assert_allclose(dynamics.offset, 2 * bias, rtol=0, atol=atol)
    noise = 1e-3
    for x, u, x_next in _random_transitions(model, bias, 20, rng, noise=noise):
        dynamics.observe_transition(x, u, x_next)
    assert np.abs(dynamics.offset - bias).max() < 5 * noise / np.sqrt(20)  # the window averages noise
    dynamics.reset()
    np.testing.assert_array_equal(dynamics.offset, 0.0)


def test_corrected_dynamics_predict_the_biased_system_step_by_step():
    rng = np.random.default_rng(1)
    nominal, biased = HoverLinearModel(CRAZYFLIE), HoverLinearModel(CRAZYFLIE, BIAS)
    dynamics = OffsetFreeDynamics(nominal, window=5)
    for x, u, x_next in _random_transitions(nominal, BIAS, 5, rng):
        dynamics.observe_transition(x, u, x_next)
    x0 = nominal.hover_state + 0.01
    actions = torch.tensor(CRAZYFLIE.hover_thrust).expand(3, 8, 4) + 0.002 * torch.randn(3, 8, 4)
    expected = LearnedDynamics(biased).trajectories(x0, actions).states
    # 8 steps of x* + A (x - x*) + B (u - u*) + offset: 12 + 4 + 3 terms of size |x| each
    atol = sum_rounding(expected.numpy(), terms=actions.shape[1] * (12 + 4 + 3))
    torch.testing.assert_close(dynamics.trajectories(x0, actions).states, expected, atol=atol, rtol=0)


def test_the_window_must_be_a_positive_whole_number_and_the_oracle_takes_none():
    for window in (0, -3, 2.5, True):
        with pytest.raises(ConfigError, match="window"):
            OffsetEstimate(STATE_NAMES, window)
    with pytest.raises(ConfigError, match="offset window"):
        make_dynamics("oracle", CRAZYFLIE, offset_window=10)


def test_offset_free_mpc_removes_the_steady_offset_plain_mpc_keeps_on_a_biased_model():
    offsets, estimates = {}, {}
    for window in (None, 10):
        dynamics = make_dynamics(HoverLinearModel(CRAZYFLIE, BIAS), CRAZYFLIE, offset_window=window)
        controller = MPCController(
            CRAZYFLIE,
            dynamics,
            make_planner("random", CRAZYFLIE),
            make_objective("hover", CRAZYFLIE, None),
        )
        env = suite.load("crazyflie", "hover", task_kwargs={"random": 1})
        recorder = Recorder()
        record = run_episode(env, controller, [recorder], seconds=4.0)
        assert record.end_reason == "time_limit"
        offsets[window] = recorder.dataset().states[-50:, :3].mean(0) - env.task.target  # the last second
        estimates[window] = getattr(dynamics, "offset", None)
    assert np.linalg.norm(offsets[None]) > 0.03, offsets  # it settles where the biased model hovers
    assert np.linalg.norm(offsets[10]) < 0.005, offsets
    # the real robot is the linearisation without the bias, so the estimate converges to -bias
    np.testing.assert_allclose(estimates[10][[3, 5]], -BIAS[[3, 5]], atol=1e-3)


def _steady_offset(controller, seed: int = 1) -> np.ndarray:
    """The mean position error over the last second of a 4 s hover of the Crazyflie under `controller`."""
    env = suite.load("crazyflie", "hover", task_kwargs={"random": seed})
    recorder = Recorder()
    assert run_episode(env, controller, [recorder], seconds=4.0).end_reason == "time_limit"
    return recorder.dataset().states[-50:, :3].mean(0) - env.task.target


def test_the_crazyflies_stack_mpc_is_offset_free_and_removes_the_bias_its_plain_twin_keeps():
    """The default as `mjlearn run` flies it (measured: median RMS 5.2 -> 3.4 cm over seeds 0-9): the
    Crazyflie's stack MPC (MPPI, terminal cost, LQR guide) on a biased model holds the target, the same
    MPC with the correction off settles where the biased model hovers."""
    from mjlearn.experiments.config import RunConfig
    from mjlearn.mpc.build import make_mpc

    config = RunConfig(robot="crazyflie", planner_options=(("samples", 200),)).resolve()
    assert config.offset_free and config.terminal_cost and config.lqr_guide
    offsets = {
        free: _steady_offset(
            make_mpc(
                dataclasses.replace(config, offset_free=free),
                CRAZYFLIE,
                HoverLinearModel(CRAZYFLIE, BIAS),
                torch.device("cpu"),
            )
        )
        for free in (True, False)
    }
    assert np.linalg.norm(offsets[False]) > 0.01, offsets  # the terminal cost and guide pull it in a little
    assert np.linalg.norm(offsets[True]) < 0.1 * np.linalg.norm(offsets[False]), offsets

    def resolved(**fields) -> bool:
        return RunConfig(**fields).resolve().offset_free

    assert not resolved(robot="ionocraft")  # not measured there
    assert resolved(robot="ionocraft_real")  # its thrusters' gain spread: a steady torque
    assert resolved(robot="ionocraft", controller="lqr", model="lstsq")  # the LQR on a fit needs it
    assert not resolved(robot="crazyflie", controller="distill")  # a policy's labelling MPC: as measured
    assert not resolved(robot="crazyflie", offset_free=False)  # the flag wins


def _flown_mpc(**fields):
    """The MPC `mjlearn run` flies for these fields, on the oracle (which needs no data)."""
    from mjlearn.experiments.config import RunConfig
    from mjlearn.mpc.build import make_mpc

    config = RunConfig(model="oracle", sim_threads=1, **fields).resolve()
    return make_mpc(config, config.robot_spec(), None, torch.device("cpu"))


def test_the_flown_mpc_carries_the_terminal_cost_where_it_was_measured():
    from mjlearn.experiments.config import RunConfig

    def terminal(**fields) -> bool:
        return _flown_mpc(**fields).objective.terminal is not None

    assert terminal(robot="crazyflie")  # its MPC: 7/10 -> 8/10 within 2 cm over seeds 0-9
    assert not terminal(robot="ionocraft") and not terminal(robot="crazyflie_real")  # not measured there
    assert not terminal(robot="crazyflie", terminal_cost=False)  # the flag wins
    assert terminal(robot="ionocraft", terminal_cost=True)
    # a policy's labelling MPC: as measured (its flight flies no MPC)
    assert not RunConfig(robot="crazyflie", controller="distill").resolve().terminal_cost


def test_the_flown_mpc_scores_the_lqr_guide_where_it_was_measured():
    from mjlearn.experiments.config import RunConfig

    def guided(**fields) -> bool:
        return _flown_mpc(**fields).guide is not None

    assert guided(robot="crazyflie")  # its MPC: MLP median 0.94 -> 0.85 cm over seeds 0-9
    assert not guided(robot="ionocraft") and not guided(robot="crazyflie_real")
    assert not guided(robot="crazyflie", lqr_guide=False)  # the flag wins
    assert not guided(robot="crazyflie", planner="shooting")  # Algorithm 1 holds one action: no guide
    assert guided(robot="ionocraft", lqr_guide=True)
    assert not RunConfig(robot="crazyflie", controller="distill").resolve().lqr_guide


def test_model_based_rl_rounds_default_to_the_robots_measured_stack():
    from mjlearn.experiments.config import RunConfig

    def resolved(**fields) -> int:
        return RunConfig(**fields).resolve().iterations

    assert resolved(robot="crazyflie_real") == 8  # MLP MPC: 3/10 -> 10/10 seeds within 5 cm
    assert resolved(robot="crazyflie_real", model="ensemble") == 8  # 9/10 within 5 cm
    assert resolved(robot="crazyflie_real", model="lstsq") == 0  # 7/10 held -> 3/10 with 8 rounds
    assert resolved(robot="crazyflie_real", model="oracle") == 0  # no model to refit
    assert resolved(robot="crazyflie_real", controller="bptt") == 0  # measured on MPC
    assert resolved(robot="crazyflie") == 0 and resolved(robot="ionocraft_real") == 0
    assert resolved(robot="crazyflie_real", iterations=2) == 2  # the flag wins
