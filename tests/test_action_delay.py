"""Control latency in the learned models: each step learned from the action that acted in it, and
MPC that plans through the actions already on their way (ModelConfig.action_delay, DelayedDynamics)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from model_data import flight
from rounding import EXACT_NMSE

from mjlearn import evaluation
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig
from mjlearn.models import load_model, make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import DelayedDynamics, LearnedDynamics, make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot
from mjlearn.suite.objectives import make_objective

VARS = ("s0", "s1", "s2")
RNG = np.random.default_rng(11)
A = 0.1 * RNG.standard_normal((3, 3))
B = 0.3 * RNG.standard_normal((3, 4))


def latent_system(delay: int, episodes: int = 30, steps: int = 40, seed: int = 0) -> Dataset:
    """x_{t+1} = x_t + A x_t + B a_t, where a_t, the acting action, was decided `delay` steps before
    (before the first decision: a fixed action a_init, as the hover thrust on a robot)."""
    rng = np.random.default_rng(seed)
    a_init = np.full(4, 0.2)
    parts = []
    for _ in range(episodes):
        decided = rng.standard_normal((steps, 4))
        acting = np.concatenate([np.tile(a_init, (delay, 1)), decided])[:steps]
        x = [rng.standard_normal(3)]
        for t in range(steps):
            x.append(x[-1] + A @ x[-1] + B @ acting[t])
        parts.append((np.zeros((steps + 1, 12)), np.stack(x), decided))
    meta = DatasetMeta(
        robot="toy",
        variables=VARS,
        units=("",) * 3,
        control_dt=0.01,
        end_reasons=("time_limit",) * episodes,
    )
    return Dataset.from_episodes(parts, meta)


def numbered(lengths=(4, 2, 6)) -> Dataset:
    """Episode e, step t: observation 100 e + t, action 100 e + t + 0.5; each episode's end reason e."""
    episodes = []
    for e, steps in enumerate(lengths):
        t = np.arange(steps + 1, dtype=float) + 100 * e
        episodes.append((np.zeros((steps + 1, 12)), t[:, None], np.stack([t[:-1] + 0.5] * 4, axis=1)))
    meta = DatasetMeta(
        robot="toy", variables=("a",), units=("",), control_dt=0.01, end_reasons=("0", "1", "2")
    )
    return Dataset.from_episodes(episodes, meta)


def test_acting_pairs_each_step_with_the_action_decided_delay_steps_before():
    data = numbered()
    assert data.acting(0) is data
    acting = data.acting(2)
    assert acting.n_episodes == 2 and acting.meta.end_reasons == ("0", "2")  # 2 steps: nothing acted
    _, observations, actions = acting.episode(0)
    np.testing.assert_array_equal(observations[:, 0], [2, 3, 4])
    np.testing.assert_array_equal(actions[:, 0], [0.5, 1.5])  # decided at steps 0 and 1
    x, u, x_next = acting.transitions()
    np.testing.assert_array_equal(u[:, 0] + 1.5, x[:, 0])  # step t's action was decided at t - 2
    np.testing.assert_array_equal(x_next[:, 0], x[:, 0] + 1)
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="action delay"):
            data.acting(bad)


def test_a_model_with_the_right_action_delay_is_exact_and_one_without_is_not():
    train, test = latent_system(1, seed=0), latent_system(1, episodes=8, seed=1)
    without = make_model("lstsq", "toy", VARS)
    without.fit(train)
    model = make_model("lstsq", "toy", VARS, action_delay=1)
    model.fit(train)
    assert evaluation.one_step(without, test)["mean_nmse"] > 0.1
    assert evaluation.one_step(model, test)["mean_nmse"] < EXACT_NMSE
    np.testing.assert_allclose(model.B.numpy(), B, atol=1e-10)
    kstep = evaluation.kstep(model, test, horizon=20, n_starts=200)
    assert max(max(v) for v in kstep["groups"].values()) < EXACT_NMSE
    _, observations, actions = test.episode(0)
    predicted = evaluation.episode_open_loop(model, observations, actions, 5, 10)
    np.testing.assert_allclose(predicted, observations[5:16], atol=1e-10)
    with pytest.raises(ConfigError, match="starts at step >= 1"):
        evaluation.episode_open_loop(model, observations, actions, 0, 10)


def test_action_delay_is_saved_with_the_model_and_bad_values_are_refused(tmp_path):
    model = make_model("mlp", "toy", VARS, action_delay=2, history=1, epochs=2)
    model.fit(latent_system(2, episodes=4))
    assert load_model(model.save(tmp_path / "m.pt")).action_delay == 2
    for bad in (-1, 0.5):
        with pytest.raises(ConfigError, match="action_delay"):
            make_model("lstsq", "toy", VARS, action_delay=bad)


def _fitted(robot_name: str, delay: int, history: int = 0):
    data = flight(robot_name, episodes=4, steps=30)
    model = make_model("lstsq", robot_name, data.variables, action_delay=delay, history=history)
    model.fit(data)
    return model, data


def test_delayed_dynamics_roll_out_through_the_pending_actions_first():
    robot = load_robot("crazyflie")
    model, data = _fitted(robot.name, 2, history=2)
    dynamics = make_dynamics(model, robot)
    assert isinstance(dynamics, DelayedDynamics)
    pending = robot.hover_thrust + np.array([[1e-3, 0, 0, -1e-3], [0, 2e-3, 0, 0]])
    dynamics.observe({"pending_actions": pending})
    x0 = torch.as_tensor(data.observations[3])
    candidates = torch.as_tensor(robot.hover_thrust + 2e-3 * RNG.standard_normal((5, 6, 4)))
    window = torch.cat([torch.as_tensor(data.observations[1:3]), torch.as_tensor(pending)], dim=1)
    predicted = dynamics.with_history(window).trajectories(x0, candidates).states
    through = torch.cat([torch.as_tensor(pending).expand(5, -1, -1), candidates], dim=1)
    expected = LearnedDynamics(model).trajectories(x0, through, window).states[:, 2:]
    torch.testing.assert_close(predicted, expected)
    assert predicted.shape == (5, 6, 12)
    with pytest.raises(ConfigError, match="1 control step.*action_delay 2"):
        dynamics.observe({"pending_actions": pending[:1]})
    with pytest.raises(ConfigError, match="pending_actions"):
        dynamics.observe({"state": data.observations[0]})


def test_mpc_on_a_delayed_model_keeps_the_acting_actions_in_its_window():
    robot = load_robot("crazyflie")
    model, data = _fitted(robot.name, 1, history=2)
    controller = MPCController(
        robot,
        make_dynamics(model, robot),
        make_planner("random", robot, samples=20, horizon=4),
        make_objective("hover", robot, data.variables),
    )
    acting, rows = robot.hover_thrust, []
    for step in range(4):
        x = data.observations[step]
        decided = controller.act({"state": x, "pending_actions": acting[None]})
        rows.append(np.concatenate([x, acting]))  # the action that acted in this step, not `decided`
        expected = [rows[max(s, 0)] for s in range(step + 1 - 2, step + 1)]
        np.testing.assert_array_equal(controller.window().numpy(), np.stack(expected))
        acting = decided  # with one step of latency it acts in the next step


def test_the_stack_gives_mpc_models_the_robots_latency_and_nothing_else():
    assert dict(RunConfig(robot="crazyflie_real").resolve().model_options)["action_delay"] == 1
    assert "action_delay" not in dict(RunConfig(robot="crazyflie").resolve().model_options)
    assert "action_delay" not in dict(
        RunConfig(robot="crazyflie_real", controller="bptt").resolve().model_options
    )
    with pytest.raises(ConfigError, match="action_delay"):
        RunConfig(robot="crazyflie_real", controller="bptt", model_options=(("action_delay", 1),))


def test_planning_through_the_latency_flies_the_realistic_crazyflie_and_fits_it_better(tmp_path):
    """crazyflie_real, least squares (seconds of exploration, a closed-form fit): the stack models
    the link's one step of latency (action_delay 1) and keeps every held-out start aloft for 3 s; the
    same model with the latency ignored fits the held-out transitions worse. Measured on 2bf6014: the
    ignored latency no longer tips these 3 s flights (with history 3 the model's past actions carry
    most of the delay: validation MSE 1.40e-4 against 1.35e-4), so the contrast asserted is the fit's,
    no longer the flight's, which was within 1 cm of the bound on both sides."""
    from mjlearn.experiments.run import run_experiment

    base = RunConfig(
        robot="crazyflie_real",
        model="lstsq",
        seconds=3.0,
        iterations=0,
        planner_options=(("horizon", 15),),
        video=False,
        sim_threads=1,
    )
    delayed = run_experiment(base, tmp_path / "delayed")
    flights = delayed["eval_flights"]
    assert [f["end_reason"] for f in flights] == ["time_limit"] * len(flights), delayed
    assert dict(json.loads((tmp_path / "delayed" / "config.json").read_text())["model_options"]) == {
        "action_delay": 1,
        "history": 3,
    }
    ignored = run_experiment(
        dataclasses.replace(base, model_options=(("action_delay", 0),)), tmp_path / "ignored"
    )
    assert ignored["fit"]["val_mse"] > delayed["fit"]["val_mse"], (ignored["fit"], delayed["fit"])
