"""Evaluation: one-step and k-step errors, calibration and the plots, on models of known quality."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from model_data import QUICK, flight, one_torch_thread, synthetic  # noqa: F401  (fixture)
from rounding import EXACT_NMSE

from mjlearn import evaluation
from mjlearn.errors import DatasetError
from mjlearn.models import make_model

VARS = ("x", "vx", "roll", "wx")
A = np.array([[0.0, 0.1, 0, 0], [0, -0.05, 0.2, 0], [0, 0, 0, 0.1], [0, 0, -0.1, -0.02]])
B = 0.05 * np.ones((4, 4))


def _linear(x, u):
    return x + A @ x + B @ u


def _exact_and_biased():
    data = synthetic(_linear, VARS, episodes=12, steps=40, spread=0.3)
    exact = make_model("lstsq", "toy", VARS)
    exact.fit(data)
    biased = make_model("lstsq", "toy", VARS)
    biased.fit(data)
    biased.A = biased.A * 1.1
    return data, exact, biased


def test_one_step_is_zero_for_the_exact_model_and_the_no_change_baseline_is_at_least_one():
    data, exact, biased = _exact_and_biased()
    metrics = evaluation.one_step(exact, data)
    assert metrics["mean_nmse"] < EXACT_NMSE
    assert all(v >= 1.0 for v in metrics["zero_change_nmse"].values())
    assert evaluation.one_step(biased, data)["mean_nmse"] > 1e-4


def test_kstep_error_is_zero_for_the_exact_model_and_grows_with_k_for_a_biased_one():
    data, exact, biased = _exact_and_biased()
    result = evaluation.kstep(exact, data, horizon=20, n_starts=50)
    assert result["k"] == list(range(1, 21)) and result["n_starts"] == 50
    assert max(max(v) for v in result["groups"].values()) < EXACT_NMSE
    grown = evaluation.kstep(biased, data, horizon=20, n_starts=50)["rmse"]
    assert all(values[-1] > 5 * values[0] for values in grown.values())
    assert evaluation.kstep(exact, data, horizon=500)["horizon"] == 40  # clipped to the longest episode


def test_kstep_at_one_matches_one_step_and_open_loop_starts_at_x0():
    train, test = flight(episodes=10).split((0.7, 0.3), seed=1)
    model = make_model("mlp", train.robot, train.variables, **QUICK["mlp"])
    model.fit(train)
    many = evaluation.kstep(model, test, horizon=1, n_starts=100_000)
    one = evaluation.one_step(model, test)
    for name in test.variables:
        if one["nmse"][name] is None:
            assert many["nmse"][name] == [None]
        else:
            assert many["nmse"][name][0] == pytest.approx(one["nmse"][name], rel=1e-6)
    _, observations, actions = test.episode(0)
    path = evaluation.open_loop(model, observations[0], actions[:10])
    assert path.shape == (11, 12) and path.dtype == np.float64
    np.testing.assert_array_equal(path[0], observations[0])


def test_calibration_of_probabilistic_models_and_none_for_deterministic_ones():
    train, test = flight(episodes=10).split((0.7, 0.3), seed=1)
    gp = make_model("gp", train.robot, train.variables, **QUICK["gp"])
    gp.fit(train)
    result = evaluation.calibration(gp, test)
    assert "wz" not in result["calibrated_variables"] and "vx" in result["calibrated_variables"]
    assert 0.3 < result["within_1sigma"] <= result["within_2sigma"] <= 1.0
    assert 0.0 < result["mean_z2"] < 10.0
    lstsq = make_model("lstsq", train.robot, train.variables)
    lstsq.fit(train)
    assert evaluation.calibration(lstsq, test)["mean_z2"] is None
    assert "calibration" in evaluation.evaluate(gp, test, horizon=5, n_starts=20)


def test_plots_are_written(tmp_path):
    data, exact, biased = _exact_and_biased()
    models = {"exact": exact, "biased": biased}
    traj = evaluation.plot_trajectories(models, data, tmp_path / "traj.png", horizon=30, start=5)
    results = {name: evaluation.kstep(m, data, horizon=20) for name, m in models.items()}
    curve = evaluation.plot_kstep(results, tmp_path / "kstep.png")
    for path in (traj, curve):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    with pytest.raises(DatasetError, match="no steps"):
        evaluation.plot_trajectories(models, data, tmp_path / "x.png", start=40)


def test_groups_of_variables():
    groups = evaluation.variable_groups(("ax", "ay", "gx", "roll", "pitch", "yaw", "z", "baro"))
    assert groups == {
        "accelerometer": ["ax", "ay"],
        "gyro": ["gx"],
        "attitude": ["roll", "pitch", "yaw"],
        "position": ["z"],
        "baro": ["baro"],
    }
    assert torch.get_num_threads() == 1


def test_the_thrust_panel_frames_the_thrusts_and_the_limit_only_where_they_come_near_it():
    from mjlearn.evaluation.flight_plots import thrust_frame
    from mjlearn.robots import load_robot

    crazyflie, x2 = load_robot("crazyflie"), load_robot(str(Path(__file__).parent / "menagerie" / "x2.xml"))
    climbing = np.linspace(crazyflie.hover_thrust[0], 0.14, 40)[:, None].repeat(4, axis=1)
    low, high, with_limit = thrust_frame(crazyflie, climbing)
    assert with_limit and low < crazyflie.hover_thrust[0] and high > crazyflie.ctrl_high.max()
    hovering = np.full((40, 4), x2.hover_thrust[0]) + np.linspace(-0.2, 0.2, 40)[:, None]  # 13 N limit
    low, high, with_limit = thrust_frame(x2, hovering)
    assert not with_limit and low < hovering.min() and hovering.max() < high < 0.5 * x2.ctrl_high.max()
    low, high, _ = thrust_frame(crazyflie, np.full((40, 4), crazyflie.hover_thrust[0]))  # constant
    assert high - low > 0.005 * crazyflie.ctrl_high.max()  # not a 1e-13 sliver
    low, high, _ = thrust_frame(crazyflie, np.zeros((0, 4)))  # no steps flown: the hover line alone
    assert low < crazyflie.hover_thrust[0] < high


def test_kstep_curves_above_the_frame_are_named_on_it(tmp_path):
    from mjlearn.evaluation.model_plots import off_scale

    curve = lambda *values: {"k": list(range(1, len(values) + 1)), "groups": {"gyro": list(values)}}  # noqa: E731
    results = {"lstsq": curve(0.2, 0.5), "physics": curve(45.0, 160.0), "mixed": curve(3.0, 40.0)}
    assert off_scale(results, "gyro", top=10.0) == ["physics"]  # only a curve wholly outside
    path = evaluation.plot_kstep(results, tmp_path / "kstep.png", top=10.0)
    assert path.stat().st_size > 10_000
