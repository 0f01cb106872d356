"""Dynamics models: what each learns, the interface's promises (dtype, angles, files, seeds), its errors."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pytest
import torch
from model_data import QUICK, flight, one_torch_thread, synthetic  # noqa: F401  (fixture)
from rounding import EPS32, sum_rounding

from mjlearn.data.history import pad
from mjlearn.errors import ConfigError, DatasetError, ModelFileError, UnknownNameError
from mjlearn.evaluation import one_step
from mjlearn.models import available_models, load_model, make_model
from mjlearn.models.features import encode

MODELS = ("lstsq", "mlp", "ensemble", "structured", "gp")
VARS = tuple(f"s{i}" for i in range(5))


def _fit(name, data, seed=0, validation=None):
    model = make_model(name, data.robot, data.variables, seed=seed, **QUICK[name])
    model.fit(data, validation)
    return model


def _split():
    return flight().split((0.7, 0.1, 0.2), seed=0)


def test_registry_has_every_model_and_refuses_unknown_names():
    assert set(MODELS) <= set(available_models())
    with pytest.raises(UnknownNameError, match="did you mean 'mlp'"):
        make_model("mpl", "ionocraft", VARS)
    with pytest.raises(ConfigError, match="no option"):
        make_model("lstsq", "ionocraft", VARS, epochs=3)


def test_lstsq_recovers_a_known_linear_system():
    rng = np.random.default_rng(1)
    a, b, c = 0.05 * rng.standard_normal((5, 5)), 0.1 * rng.standard_normal((5, 4)), rng.standard_normal(5)
    data = synthetic(lambda x, u: x + a @ x + b @ u + c, VARS, episodes=5, steps=40)
    model = _fit("lstsq", data)
    np.testing.assert_allclose(model.A.numpy(), a, atol=1e-10)
    np.testing.assert_allclose(model.B.numpy(), b, atol=1e-10)
    np.testing.assert_allclose(model.c.numpy(), c, atol=1e-10)


def test_mlp_beats_lstsq_on_a_nonlinear_system():
    def step(x, u):
        return x + 0.3 * np.sin(2 * x[[1, 2, 3, 4, 0]]) * np.tanh(u[[0, 1, 2, 3, 0]]) - 0.1 * x

    train, test = synthetic(step, VARS, episodes=40, seed=0), synthetic(step, VARS, episodes=10, seed=1)
    lstsq, mlp = make_model("lstsq", "toy", VARS), make_model("mlp", "toy", VARS, epochs=80)
    errors = {model.name: one_step(model, test)["mean_nmse"] for model in (lstsq, mlp) if model.fit(train)}
    assert errors["mlp"] < 0.3 * errors["lstsq"], errors


def test_a_linear_skip_keeps_least_squares_precision_on_a_linear_system():
    """Near hover a flyer's change is nearly linear: a network with a linear skip keeps what least
    squares resolves, one without rebuilds it from ReLUs and stays far from it."""
    rng = np.random.default_rng(3)
    a, b = 0.05 * rng.standard_normal((5, 5)), 0.1 * rng.standard_normal((5, 4))
    train, test = (synthetic(lambda x, u: x + a @ x + b @ u, VARS, episodes=20, seed=s) for s in (0, 1))
    errors = {}
    for name, options in (("lstsq", {}), ("mlp", {}), ("mlp+skip", {"linear_skip": True})):
        extra = {} if name == "lstsq" else {"epochs": 30}
        model = make_model(name.partition("+")[0], "toy", VARS, **options, **extra)
        model.fit(train)
        errors[name] = one_step(model, test)["mean_nmse"]
    assert errors["lstsq"] < 1e-12, errors
    assert errors["mlp+skip"] < 0.1 * errors["mlp"], errors


@pytest.mark.parametrize("name", MODELS)
def test_each_model_beats_predicting_no_change_on_held_out_flights(name):
    train, validation, test = _split()
    metrics = one_step(_fit(name, train, validation=validation), test)
    assert metrics["nmse"]["wz"] is None  # the Ionocraft's yaw rate never changes: pure rounding
    assert metrics["mean_nmse"] < 0.5, metrics["nmse"]
    assert metrics["mean_nmse"] < 0.5 * metrics["zero_change_mean_nmse"]


@pytest.mark.parametrize("name", ("lstsq", "mlp", "ensemble", "gp"))
def test_models_learn_from_imu_observations(name):
    train, test = flight(episodes=10, obs="imu").split((0.8, 0.2), seed=0)
    assert "roll" in train.variables and "x" not in train.variables
    metrics = one_step(_fit(name, train), test)
    assert metrics["mean_nmse"] < 0.5 * metrics["zero_change_mean_nmse"], metrics["nmse"]


def test_structured_model_needs_the_full_state():
    with pytest.raises(ConfigError, match="full 12-state"):
        make_model("structured", "ionocraft", flight(episodes=10, obs="imu").variables)


@pytest.mark.parametrize("name", MODELS)
def test_save_load_round_trip_predicts_identically(name, tmp_path):
    train, _, test = _split()
    model = _fit(name, train)
    if name in ("mlp", "ensemble"):  # and the same network with a linear skip
        model = make_model(name, "ionocraft", train.variables, **QUICK[name], linear_skip=True)
        model.fit(train)
    loaded = load_model(model.save(tmp_path / "model.pt"), robot="ionocraft", variables=train.variables)
    assert type(loaded) is type(model) and loaded.config == model.config
    x, u, _ = test.transitions()
    x, u = torch.as_tensor(x), torch.as_tensor(u)
    assert torch.equal(loaded.predict(x, u), model.predict(x, u))
    for a, b in zip(loaded.predict_with_variance(x, u), model.predict_with_variance(x, u)):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=0.0)


def test_files_for_another_robot_or_observation_set_and_broken_files_are_refused(tmp_path):
    train, _, _ = _split()
    path = _fit("mlp", train).save(tmp_path / "model.pt")
    with pytest.raises(ModelFileError, match="robot 'ionocraft', not 'crazyflie'"):
        load_model(path, robot="crazyflie")
    with pytest.raises(ModelFileError, match="trained on observations"):
        load_model(path, variables=train.variables[:-1])
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:300])
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    pickled = tmp_path / "pickled.pt"
    torch.save({"metadata": "{}", "tensors": {}, "object": argparse.Namespace(a=1)}, pickled)
    for bad in (truncated, foreign, pickled, tmp_path / "missing.pt"):
        with pytest.raises(ModelFileError):
            load_model(bad)
    with pytest.raises(DatasetError, match="for robot"):
        _fit("mlp", train).fit(flight("crazyflie", episodes=4, steps=30))


@pytest.mark.parametrize("name", ("mlp", "ensemble"))
def test_same_seed_gives_the_same_model(name):
    train, _, test = _split()
    x, u, _ = test.transitions()
    x, u = torch.as_tensor(x), torch.as_tensor(u)
    first, again, other = (_fit(name, train, seed=s) for s in (3, 3, 4))
    assert torch.equal(first.predict(x, u), again.predict(x, u))
    assert not torch.equal(first.predict(x, u), other.predict(x, u))
    expected = first.predict(x, u)
    first.fit(train)  # a refit starts afresh from the seed
    assert torch.equal(first.predict(x, u), expected)


def test_states_accumulate_in_float64():
    """The Ionocraft moves ~1e-5 m per step near z = 0.5 m, where float32 spacing is 6e-8 m."""
    train, _, test = _split()
    model = _fit("mlp", train)
    x, u, _ = test.transitions()
    x64, u64 = torch.as_tensor(x), torch.as_tensor(u)
    x_next = model.predict(x64, u64)
    assert x_next.dtype == torch.float64
    assert model.predict(x64.float(), u64.float()).dtype == torch.float32
    z = train.variables.index("z")
    step = x_next[:, z] - x64[:, z]
    delta = model._delta(x64, u64, None, pad(x64, u64, 0))[
        :, z
    ].double()  # the float32 change, before it is added
    # x + delta in float64 rounds once, at eps |x|: the change itself keeps all its float32 digits
    torch.testing.assert_close(step, delta, rtol=0, atol=sum_rounding(x[:, z], terms=1))


def test_constant_targets_are_predicted_at_their_mean():
    train, _, test = _split()
    model = _fit("mlp", train)
    wz = train.variables.index("wz")
    assert model.targets.scale[wz] == 0.0  # set to exactly 0 for an uninformative column
    x, u, _ = test.transitions()
    change = model.predict(torch.as_tensor(x), torch.as_tensor(u))[:, wz] - torch.as_tensor(x)[:, wz]
    mean = float(model.targets.mean[wz])  # the change in float32 (eps32 |mean|), then x + it, - x
    bound = EPS32 * abs(mean) + sum_rounding(np.abs(x[:, wz]) + abs(mean), terms=2)
    assert float((change - mean).abs().max()) <= bound


def test_angles_across_pi_use_cos_sin_and_wrap_the_output():
    def step(x, u):
        yaw = (x[0] + 0.2 + 0.1 * np.sin(x[0]) + np.pi) % (2 * np.pi) - np.pi
        return np.array([yaw, 0.9 * x[1] + 0.1 * u[0]])

    variables = ("yaw", "s")
    data = synthetic(step, variables, episodes=30, steps=60, spread=2.0)
    model = make_model("mlp", "toy", variables, epochs=40)
    model.fit(data)
    x = torch.tensor([[np.pi - 0.05, 0.0], [-np.pi + 0.05, 0.0], [np.pi - 1e-9, 0.0]], dtype=torch.float64)
    u = torch.zeros(3, 4, dtype=torch.float64)
    across = torch.tensor([[np.pi - 1e-9, 0.0], [-np.pi + 1e-9, 0.0]], dtype=torch.float64)
    features = encode(across, u[:2], model._angles_t)
    torch.testing.assert_close(features[0], features[1], atol=1e-8, rtol=0)  # -pi and pi: the same input
    predicted = model.predict(x, u)[:, 0]
    expected = torch.tensor([step(row.numpy(), np.zeros(4))[0] for row in x], dtype=torch.float64)
    assert torch.all(predicted >= -np.pi) and torch.all(predicted < np.pi)
    assert torch.all((predicted - expected + np.pi) % (2 * np.pi) - np.pi < 0.02), (predicted, expected)
    assert one_step(model, data)["mean_nmse"] < 0.02


def test_normalisation_statistics_come_from_the_training_split_only():
    train, validation, _ = _split()
    shifted = dataclasses.replace(validation, observations=validation.observations + 10.0)
    alone = _fit("mlp", train)
    with_validation = make_model("mlp", train.robot, train.variables, epochs=1)
    with_validation.fit(train, shifted)
    x, u, x_next = train.transitions()
    features = encode(torch.as_tensor(x), torch.as_tensor(u), alone._angles_t)
    torch.testing.assert_close(alone.inputs.mean, features.mean(0), rtol=1e-12, atol=0)
    assert torch.equal(alone.inputs.mean, with_validation.inputs.mean)
    assert torch.equal(alone.targets.scale, with_validation.targets.scale)


@pytest.mark.parametrize("name", ("ensemble", "gp"))
def test_predicted_variance_grows_off_the_training_distribution(name):
    train, _, test = _split()
    model = _fit(name, train)
    x, u, _ = test.transitions()
    x, u = torch.as_tensor(x), torch.as_tensor(u)
    far = x.clone()
    velocity = [train.variables.index(v) for v in ("vx", "vy", "vz")]
    far[:, velocity] += 20 * x[:, velocity].std(0)
    _, near_variance = model.predict_with_variance(x, u)
    _, far_variance = model.predict_with_variance(far, u)
    ratio = far_variance[:, velocity].mean(0) / near_variance[:, velocity].mean(0)
    assert torch.all(ratio > 3.0), ratio
    assert torch.all(near_variance >= 0)


def test_ensemble_members_and_their_mean():
    train, _, test = _split()
    model = _fit("ensemble", train)
    assert model.n_members == 5
    x, u, _ = test.transitions()
    x, u = torch.as_tensor(x[:50]), torch.as_tensor(u[:50])
    per_member = torch.stack([model.predict(x, u, torch.full((50,), k)) for k in range(5)])
    assert not torch.equal(per_member[0], per_member[1])
    mixed = model.predict(x, u, torch.arange(50) % 5)
    torch.testing.assert_close(mixed, per_member[torch.arange(50) % 5, torch.arange(50)])
    torch.testing.assert_close(model.predict(x, u), per_member.mean(0), rtol=1e-5, atol=1e-9)
    with pytest.raises(ConfigError, match="member"):
        model.predict(x, u, torch.full((50,), 5))


def test_wrong_shapes_are_refused():
    train, _, _ = _split()
    model = _fit("lstsq", train)
    with pytest.raises(ConfigError, match=r"\(N, 12\)"):
        model.predict(torch.zeros(3, 11), torch.zeros(3, 4))
    with pytest.raises(ConfigError, match="not been fitted"):
        make_model("mlp", "ionocraft", train.variables).predict(torch.zeros(3, 12), torch.zeros(3, 4))
