"""Dataset channels and flights: extra per-row inputs a model may take, and splits that keep flights whole."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_data import one_torch_thread  # noqa: F401  (one torch thread: the cores are shared)

from mjlearn.data import Dataset, DatasetMeta
from mjlearn.errors import DatasetError
from mjlearn.evaluation import kstep, one_step
from mjlearn.models import load_model, make_model


def varying_steps(episodes: int = 30, steps: int = 20, seed: int = 0) -> Dataset:
    """x = (position, velocity) moving at its velocity for a step of random duration dt, pushed by u."""
    rng = np.random.default_rng(seed)
    observations, actions, channels, flights = [], [], [], []
    for e in range(episodes):
        x = rng.normal(size=2)
        dt = rng.choice([0.02, 0.04, 0.08], size=steps + 1)
        u = rng.normal(size=(steps, 4))
        rows = [x]
        for t in range(steps):
            p, v = rows[-1]
            rows.append(np.array([p + v * dt[t], v + 0.5 * u[t, 0] * dt[t]]))
        observations.append(np.stack(rows))
        actions.append(u)
        channels.append(dt[:, None])
        flights.append(e // 3)  # three episodes per flight
    meta = DatasetMeta(
        robot="toy",
        control_dt=0.04,
        variables=("p", "v"),
        units=("m", "m/s"),
        state_variables=(),
        channels=("dt",),
        channel_units=("s",),
        flights=tuple(flights),
    )
    episodes_ = [(np.zeros((o.shape[0], 0)), o, a) for o, a in zip(observations, actions)]
    return Dataset.from_episodes(episodes_, meta, channels=channels)


def test_a_model_taking_the_step_duration_beats_one_without_it(tmp_path):
    data = varying_steps()
    train, test = data.split((0.7, 0.3), seed=0)
    blind = make_model("lstsq", "toy", data.variables)
    blind.fit(train)
    timed = make_model("mlp", "toy", data.variables, channels=("dt",), epochs=150, seed=0)
    timed.fit(train)
    assert one_step(timed, test)["nmse"]["p"] < 0.2 * one_step(blind, test)["nmse"]["p"]
    # the channel travels with the model file and into k-step rollouts (fed the true durations)
    back = load_model(timed.save(tmp_path / "m.pt"))
    assert back.channels == ("dt",) and back.channel_defaults.tolist() == pytest.approx([0.04])
    assert kstep(back, test, horizon=5, n_starts=50)["nmse"]["p"][0] == pytest.approx(
        one_step(timed, test)["nmse"]["p"], rel=0.5
    )
    with pytest.raises(DatasetError, match=r"takes channel\(s\) \['vbat'\] as input"):
        make_model("lstsq", "toy", data.variables, channels=("vbat",)).fit(train)
    with pytest.raises(Exception, match=r"channels \['dt'\] of shape \(N, 1\)"):
        back.predict(torch.zeros(2, 2, dtype=torch.float64), torch.zeros(2, 4), channels=torch.zeros(2, 3))


def test_channels_and_flights_survive_files_selection_and_concatenation(tmp_path):
    data = varying_steps(episodes=6, steps=4)
    back = Dataset.load(data.save(tmp_path / "d.npz"))
    np.testing.assert_array_equal(back.channels, data.channels)
    assert back.meta.flights == (0, 0, 0, 1, 1, 1) and back.n_flights == 2
    picked = data.select([4, 1])
    assert picked.meta.flights == (1, 0)
    np.testing.assert_array_equal(picked.episode_channels(0), data.episode_channels(4))
    both = data.concatenate(data)
    assert both.meta.flights == (0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3) and both.channels.shape[0] == 2 * 30
    first, second = data.split((0.5, 0.5), seed=3)
    assert {first.meta.flights, second.meta.flights} == {(0, 0, 0), (1, 1, 1)}
    np.testing.assert_array_equal(data.transition_channels()[:4, 0], data.episode_channels(0)[:4, 0])
    with pytest.raises(DatasetError, match="one row per state with one column per named channel"):
        Dataset(data.states, data.observations, data.actions, data.lengths, data.meta, data.channels[:, :0])
