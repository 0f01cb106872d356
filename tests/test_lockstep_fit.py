"""Many models in one fit (mjlearn.models.stacked): K networks trained as one stacked network give each
model the fit it gets alone, to float32 rounding over a short fit and within the seed-to-seed spread
over a long one, each with its own data, seed, Adam steps and best epoch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from model_data import one_torch_thread, synthetic  # noqa: F401 (one torch thread: a fixture)
from rounding import EPS32, sum_rounding

from mjlearn.errors import ConfigError
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.lockstep import fit_together
from mjlearn.experiments.run import explore_run, new_model
from mjlearn.models import make_model
from mjlearn.models.stacked import fit_stacked, stackable

VARS = tuple(f"s{i}" for i in range(5))
OPTIONS = {"hidden": 32, "layers": 2, "batch_size": 32, "linear_skip": True}
A = np.random.default_rng(3).normal(scale=0.05, size=(5, 5))
B = np.random.default_rng(4).normal(scale=0.05, size=(5, 4))


def step(x, u):
    return x + A @ np.tanh(x) + B @ u


def datasets(episodes: list[int]) -> list:
    """A study's seeds' data: each its own number of episodes (so its own rows and batches an epoch)."""
    return [synthetic(step, VARS, episodes=n, steps=40, seed=10 + k) for k, n in enumerate(episodes)]


def models(count: int, **options) -> list:
    return [make_model("mlp", "toy", VARS, seed=100 + k, **(OPTIONS | options)) for k in range(count)]


def parameters(model) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in model.module.parameters()])


def both_ways(data: list, epochs: int, with_validation: list[bool]) -> tuple[list, list, list, list]:
    """Each model fitted alone and all of them stacked: (alone models, their histories, stacked, theirs)."""
    splits = [d.split((0.8, 0.2), seed=k) for k, d in enumerate(data)]
    trains = [train for train, _ in splits]
    validations = [val if keep else None for (_, val), keep in zip(splits, with_validation)]
    alone = models(len(data), epochs=epochs)
    alone_histories = [m.fit(t, v) for m, t, v in zip(alone, trains, validations)]
    stacked = models(len(data), epochs=epochs)
    return alone, alone_histories, stacked, fit_stacked(stacked, trains, validations)


def test_a_short_stacked_fit_gives_each_model_its_fit_alone_to_float32_rounding():
    # rows 256, 384, 160 (0.8 of 8, 12, 5 episodes x 40): 8, 12 and 5 steps an epoch, partial last
    # batches; the third has no validation (it keeps its last epoch, the others their best)
    epochs = 3
    alone, alone_histories, stacked, histories = both_ways(datasets([8, 12, 5]), epochs, [True, True, False])
    for ours, theirs, history, expected in zip(stacked, alone, histories, alone_histories):
        start = parameters(models(1, epochs=epochs)[0]) if ours is stacked[0] else None
        weights = parameters(theirs)
        steps = epochs * int(np.ceil(expected["n_train"] / OPTIONS["batch_size"]))
        # each Adam step's gradient sums a batch of rows in float32; the differences compound per step
        bound = sum_rounding(weights, steps * OPTIONS["batch_size"], EPS32)
        np.testing.assert_allclose(parameters(ours).numpy(), weights.numpy(), rtol=0, atol=bound)
        if start is not None:  # the fit moved the weights far beyond the rounding allowed
            assert float((weights - start).abs().max()) > 10 * bound
        assert history["n_train"] == expected["n_train"] and history.get("best_epoch") == expected.get(
            "best_epoch"
        )
        np.testing.assert_allclose(history["train_loss"], expected["train_loss"], rtol=1e-4)
        assert len(ours.train_log) == epochs and ours.fitted and ours.robot_digest == theirs.robot_digest
        x, u = torch.zeros(3, len(VARS), dtype=torch.float64), torch.ones(3, 4, dtype=torch.float64)
        prediction = theirs.predict(x, u)
        assert torch.allclose(ours.predict(x, u), prediction, rtol=0, atol=sum_rounding(prediction, 32, 1e-5))
    assert "best_epoch" not in histories[2]  # no validation: no best epoch, the last weights kept


def test_a_long_stacked_fit_is_within_the_seed_to_seed_spread_of_fits_alone():
    # over many steps float32 rounding grows as it does between two machines: the weights part,
    # the fits' quality does not (each seed's best validation loss within the seeds' spread)
    _, alone_histories, _, histories = both_ways(datasets([6, 7, 8, 9]), 40, [True] * 4)
    alone_losses = np.array([h["best_val_loss"] for h in alone_histories])
    losses = np.array([h["best_val_loss"] for h in histories])
    spread = alone_losses.max() - alone_losses.min()
    assert spread > 0
    assert np.all(np.abs(losses - alone_losses) <= spread)


def test_a_stacked_fit_refuses_models_that_do_not_stack():
    data = datasets([4, 4])
    with pytest.raises(ConfigError, match="one class and config"):
        fit_stacked([*models(1), *models(1, hidden=16)], data, [None, None])
    ensemble = make_model("ensemble", "toy", VARS, members=2, hidden=8, epochs=1)
    assert not stackable(ensemble) and stackable(models(1)[0])
    with pytest.raises(ConfigError, match="one class and config"):
        fit_stacked([ensemble], data[:1], [None])
    with pytest.raises(ConfigError, match="one training set"):
        fit_stacked(models(2), data[:1], [None])


def test_a_batch_of_runs_fits_the_models_that_stack_in_one_fit_and_the_others_alone(tmp_path):
    base = RunConfig(
        robot="ionocraft", video=False, explore_episodes=3, explore_steps=20, model_options=(("epochs", 2),)
    )
    configs = [dataclasses.replace(base, seed=s) for s in (0, 1)]
    configs.append(dataclasses.replace(base, model="lstsq", model_options=()))
    runs = [explore_run(c, tmp_path / str(i)) for i, c in enumerate(configs)]
    fits = fit_together(runs)
    for run, (model, fit) in zip(runs[:2], fits[:2]):
        assert fit["stacked"] == 2 and fit["n_train"] > 0
        alone, train, validation = new_model(run.config, run.data, run.device)
        expected = alone.fit(train, validation)
        assert fit["best_epoch"] == expected["best_epoch"]
        weights = parameters(alone)
        steps = 2 * int(np.ceil(expected["n_train"] / alone.config.batch_size))
        bound = sum_rounding(weights, steps * alone.config.batch_size, EPS32)
        np.testing.assert_allclose(parameters(model).numpy(), weights.numpy(), rtol=0, atol=bound)
    model, fit = fits[2]
    assert model.name == "lstsq" and model.fitted and "stacked" not in fit
