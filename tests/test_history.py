"""Models with history: windows of past observations and actions, from the data to the MPC's horizon."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from model_data import QUICK, flight, one_torch_thread, synthetic  # noqa: F401  (fixture)
from rounding import EXACT_NMSE

from mjlearn import evaluation
from mjlearn.cli import main
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.data.history import dataset_windows, episode_windows, pad, shift, window_at
from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment
from mjlearn.models import load_model, make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics, make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot
from mjlearn.suite.objectives import make_objective

MODELS = ("lstsq", "mlp", "ensemble", "structured", "gp")
VARS = ("s0", "s1", "s2")
RNG = np.random.default_rng(5)
A = 0.1 * RNG.standard_normal((3, 3))
B = 0.3 * RNG.standard_normal((3, 4))


def numbered(lengths=(4, 2, 6)) -> Dataset:
    """Episodes whose every observation and action says where it is: episode e, step t -> 100 e + t."""
    episodes = []
    for e, steps in enumerate(lengths):
        t = np.arange(steps + 1, dtype=float) + 100 * e
        observations = np.stack([t, -t], axis=1)
        actions = np.stack([t[:-1] + 0.5] * 4, axis=1)
        episodes.append((np.zeros((steps + 1, 12)), observations, actions))
    meta = DatasetMeta(robot="toy", variables=("a", "b"), units=("", ""), control_dt=0.01)
    return Dataset.from_episodes(episodes, meta)


def delayed_system(episodes: int = 30, steps: int = 40, seed: int = 0) -> Dataset:
    """x_{t+1} = x_t + A x_t + B u_{t-1}: the action acts one step late (u_{-1} is u_0, as padded)."""
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(episodes):
        u = rng.standard_normal((steps, 4))
        x = [rng.standard_normal(3)]
        for t in range(steps):
            x.append(x[-1] + A @ x[-1] + B @ u[max(t - 1, 0)])
        parts.append((np.zeros((steps + 1, 12)), np.stack(x), u))
    meta = DatasetMeta(robot="toy", variables=VARS, units=("",) * 3, control_dt=0.01)
    return Dataset.from_episodes(parts, meta)


def test_windows_are_the_previous_rows_of_the_episode_padded_with_its_first_row():
    data = numbered()
    windows = dataset_windows(data, 3)
    assert windows.shape == (data.n_transitions, 3, 2 + 4)
    x, _, _ = data.transitions()
    row = 0
    for e in range(data.n_episodes):
        _, observations, actions = data.episode(e)
        for t in range(int(data.lengths[e])):
            for j, s in enumerate(range(t - 3, t)):  # oldest first
                kept = max(s, 0)  # before the episode: its first row, repeated
                np.testing.assert_array_equal(windows[row, j, :2], observations[kept])
                np.testing.assert_array_equal(windows[row, j, 2:], actions[kept])
                assert windows[row, j, 0] // 100 == e  # never a row of another episode
            np.testing.assert_array_equal(window_at(observations, actions, t, 3), windows[row])
            assert x[row, 0] == observations[t, 0]  # windows line up with Dataset.transitions
            row += 1
    assert dataset_windows(data, 0).shape == (data.n_transitions, 0, 6)
    model = make_model("lstsq", "toy", ("a", "b"), history=3)
    np.testing.assert_array_equal(model.transitions(data).context, windows)


def test_shift_and_pad_build_the_same_windows_as_the_data():
    _, observations, actions = numbered().episode(2)
    x, u = torch.from_numpy(observations[:-1]), torch.from_numpy(actions)
    window = pad(x[:1], u[:1], 2)
    for t, expected in enumerate(episode_windows(observations, actions, 2)):
        np.testing.assert_array_equal(window[0].numpy(), expected)
        window = shift(window, x[t : t + 1], u[t : t + 1])


def test_history_must_be_a_whole_number_of_steps():
    for bad in (-1, 1.5, True, "3"):
        for name in ("lstsq", "mlp", "gp"):
            with pytest.raises(ConfigError, match="history must be a whole number >= 0"):
                make_model(name, "ionocraft", VARS, history=bad)
    with pytest.raises(ConfigError, match="history"):
        RunConfig(model="mlp", model_options=(("history", -2),))
    with pytest.raises(ConfigError, match="oracle takes no model options"):
        RunConfig(model="oracle", model_options=(("history", 3),))


def test_lstsq_needs_history_to_learn_a_delayed_action_and_with_it_is_exact():
    train, test = delayed_system(seed=0), delayed_system(episodes=8, seed=1)
    without = make_model("lstsq", "toy", VARS)
    without.fit(train)
    model = make_model("lstsq", "toy", VARS, history=1)
    model.fit(train)
    assert evaluation.one_step(without, test)["mean_nmse"] > 0.1
    assert evaluation.one_step(model, test)["mean_nmse"] < EXACT_NMSE
    np.testing.assert_allclose(model.A.numpy(), A, atol=1e-10)
    np.testing.assert_allclose(model.B.numpy(), 0.0, atol=1e-10)  # the current action does nothing yet
    np.testing.assert_allclose(model.H[:, 3:].numpy(), B, atol=1e-10)  # the window's action does
    # k-step: from every start, padded ones included, the window shifts through the exact predictions
    kstep = evaluation.kstep(model, test, horizon=20, n_starts=300)
    assert max(max(v) for v in kstep["groups"].values()) < EXACT_NMSE


def test_mlp_with_history_beats_the_same_mlp_without_on_a_delayed_system():
    train, test = delayed_system(seed=0), delayed_system(episodes=8, seed=1)
    errors = {}
    for history in (0, 2):
        model = make_model("mlp", "toy", VARS, epochs=60, history=history)
        model.fit(train)
        errors[history] = evaluation.one_step(model, test)["mean_nmse"]
    assert errors[2] < 0.3 * errors[0], errors


@pytest.mark.parametrize("name", MODELS)
def test_every_model_with_history_trains_saves_loads_and_predicts_from_its_window(name, tmp_path):
    train, test = flight().split((0.75, 0.25), seed=0)
    model = make_model(name, train.robot, train.variables, history=2, **QUICK[name])
    model.fit(train)
    assert model.history == 2
    path = model.save(tmp_path / "model.pt")
    loaded = load_model(path, robot=train.robot, variables=train.variables)
    assert loaded.history == 2 and loaded.config == model.config
    t = model.transitions(test)
    x, u = torch.as_tensor(t.x), torch.as_tensor(t.u)
    context = torch.as_tensor(t.context)
    predicted = model.predict(x, u, context=context)
    assert torch.equal(loaded.predict(x, u, context=context), predicted)
    metrics = evaluation.one_step(model, test)
    assert metrics["mean_nmse"] < 0.5 * metrics["zero_change_mean_nmse"], metrics["nmse"]
    other = context.clone()
    other[:, :, -4:] += 2.0 * float(u.std())  # other past thrusts: another prediction
    assert not torch.allclose(model.predict(x, u, context=other), predicted)
    assert torch.equal(model.predict(x, u), model.predict(x, u, context=pad(x, u, 2)))
    with pytest.raises(ConfigError, match="history window of shape"):
        model.predict(x, u, context=context[:, :1])


def test_model_dynamics_shift_the_window_along_the_horizon():
    """An exact delayed model's predicted trajectories equal the true system's, window included."""
    model = make_model("lstsq", "toy", VARS, history=1)
    model.fit(delayed_system())
    rng = np.random.default_rng(2)
    x0, previous_u = rng.standard_normal(3), rng.standard_normal(4)
    actions = rng.standard_normal((5, 6, 4))
    window = torch.from_numpy(np.concatenate([rng.standard_normal(3), previous_u])[None])
    dynamics = LearnedDynamics(model)
    assert dynamics.history == 1 and make_dynamics(model, load_robot("crazyflie")).history == 1
    predicted = dynamics.with_history(window).trajectories(torch.from_numpy(x0), torch.from_numpy(actions))
    for n in range(5):
        x, true = x0, []
        for t in range(6):
            x = x + A @ x + B @ (previous_u if t == 0 else actions[n, t - 1])
            true.append(x)
        np.testing.assert_allclose(predicted.states[n].numpy(), np.stack(true), rtol=0, atol=1e-10)
    # no past at all: each candidate's window is its own first row, as at an episode's first step
    first = dynamics.trajectories(torch.from_numpy(x0), torch.from_numpy(actions)).states
    x1 = x0 + A @ x0 + B @ actions[0, 0]
    np.testing.assert_allclose(first[0, 0].numpy(), x1, atol=1e-10)
    with pytest.raises(ConfigError, match="history window"):
        dynamics.trajectories(torch.from_numpy(x0), torch.from_numpy(actions), window[:, :3])


def test_mpc_keeps_its_last_observations_and_actions_as_the_window():
    robot = load_robot("crazyflie")
    data = flight("crazyflie", episodes=4, steps=30)
    model = make_model("lstsq", robot.name, data.variables, history=3)
    model.fit(data)
    controller = MPCController(
        robot,
        LearnedDynamics(model),
        make_planner("random", robot, samples=20, horizon=4),
        make_objective("hover", robot, data.variables),
    )
    assert controller.window() is None  # the first decision has no past
    rows = []
    for step in range(5):
        x = data.observations[step]
        action = controller.act({"state": x})
        rows.append(np.concatenate([x, action]))
        expected = [rows[max(s, 0)] for s in range(step + 1 - 3, step + 1)]
        np.testing.assert_array_equal(controller.window().numpy(), np.stack(expected))
    controller.reset()
    assert controller.window() is None


def test_mpc_with_history_flies_the_crazyflie(tmp_path):
    config = RunConfig(
        robot="crazyflie",
        model="mlp",
        seconds=1.0,
        explore_episodes=8,
        model_options=(("epochs", 40), ("history", 2)),
        video=False,
    )
    metrics = run_experiment(config, tmp_path)
    assert metrics["success"] and metrics["seconds_aloft"] == pytest.approx(1.0), metrics
    assert metrics["mpc_fallbacks"] == 0
    assert json.loads((tmp_path / "config.json").read_text())["model_options"]["history"] == 2
    model = load_model(tmp_path / "model.pt")
    assert model.history == 2 and (tmp_path / "prediction.png").stat().st_size > 10_000


def test_train_and_evaluate_a_history_model_from_the_command_line(tmp_path, capsys):
    data, test = tmp_path / "train.npz", tmp_path / "test.npz"
    flight(episodes=6, steps=60).save(data)
    flight(episodes=3, steps=60, seed=1).save(test)
    out = tmp_path / "m"
    args = ["train", "--data", str(data), "--model", "mlp", "--out", str(out), "--epochs", "3"]
    assert main([*args, "--model-option", "history=3"]) == 0
    assert json.loads((out / "metrics.json").read_text())["config"]["history"] == 3
    evaluate = ["evaluate", "--model", str(out), "--data", str(test), "--out", str(tmp_path / "e")]
    assert main([*evaluate, "--horizon", "10", "--starts", "20"]) == 0
    kstep = json.loads((tmp_path / "e" / "kstep.json").read_text())
    assert kstep["kstep"]["horizon"] == 10 and kstep["one_step"]["mean_nmse"] > 0
    capsys.readouterr()
    assert main([*args, "--model-option", "history=-1"]) == 2
    assert "history must be a whole number" in capsys.readouterr().err
