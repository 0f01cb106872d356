"""Dynamics-model speed: training seconds per epoch and batched prediction throughput, per model.

Each figure sits beside its reference measured in the same run: a bare torch 2 x 100 MLP trained with
fused Adam on the same tensors (s/epoch), and the same MLP's bare forward pass (samples/s).
Data are random states near hover: the speed, not the skill, is measured.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from mjlearn.bench.common import near_hover
from mjlearn.bench.timing import measure
from mjlearn.models import available_models, make_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES

ROBOT = "crazyflie"
TRANSITIONS = 25_000  # training-set size of the s/epoch figures
BATCHES = (1000, 5000)  # N of the throughput figures


def _bare_mlp() -> torch.nn.Module:
    torch.manual_seed(0)
    layers = [torch.nn.Linear(19, 100), torch.nn.ReLU(), torch.nn.Linear(100, 100), torch.nn.ReLU()]
    return torch.nn.Sequential(*layers, torch.nn.Linear(100, 12))


def _bare_epoch_s(n: int) -> float:
    net, x, y = _bare_mlp(), torch.randn(n, 19), torch.randn(n, 12)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, fused=True)

    def epoch() -> None:
        order = torch.randperm(n)
        for start in range(0, n, 256):
            index = order[start : start + 256]
            loss = torch.mean((net(x[index]) - y[index]) ** 2)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()

    return measure(epoch, repeats=3, warmup=1)["median_s"]


def _options(name: str, epochs: int, quick: bool) -> dict:
    if name == "residual":  # the 12-state has no accelerometer to identify the physics gains from
        return {"epochs": epochs, "identify": ""}
    if name in ("mlp", "ensemble", "structured"):
        return {"epochs": epochs}
    return {"max_points": 500} if name == "gp" and quick else {}


def train_s_per_epoch(quick: bool = False) -> dict:
    """Seconds per training epoch on 25k transitions (lstsq and gp: seconds per whole fit).

    `quick`: 5k transitions, and the GP on 500 points instead of its default 2000.
    """
    n = 5_000 if quick else TRANSITIONS
    data = near_hover(load_robot(ROBOT), episodes=50, steps=n // 50)
    epochs = 1 if quick else 3
    results: dict = {
        "transitions": data.n_transitions,
        "torch_threads": torch.get_num_threads(),
        "reference_bare_mlp_adam_s_per_epoch": _bare_epoch_s(data.n_transitions),
    }
    for name in available_models():
        options = _options(name, epochs, quick)
        closed_form = name in ("lstsq", "gp", "physics")  # one fit, not epochs (the GP: too slow to repeat)

        def fit() -> None:
            make_model(name, ROBOT, STATE_NAMES, **options).fit(data)  # noqa: B023

        timing = measure(fit, repeats=1 if closed_form else 3, warmup=0 if closed_form else 1)
        key = f"{name}.fit_s" if closed_form else f"{name}.s_per_epoch"
        results[key] = timing["median_s"] / (1 if closed_form else epochs)
    return results


def predict_throughput(quick: bool = False) -> dict:
    """Model-steps per second of `predict` at N = 1000 and 5000 (float64 states in), per model."""
    data = near_hover(load_robot(ROBOT), episodes=50, steps=40)
    results: dict = {"torch_threads": torch.get_num_threads()}
    rng = np.random.default_rng(1)
    repeats = 5 if quick else 20
    net = _bare_mlp()
    for n in BATCHES:
        features = torch.randn(n, 19)
        with torch.no_grad():
            bare = measure(lambda: net(features), repeats=repeats, warmup=2)["median_s"]  # noqa: B023
        results[f"reference_bare_mlp_forward.N{n}"] = n / bare
    for name in available_models():
        model = make_model(name, ROBOT, STATE_NAMES, **_options(name, 1, quick))
        model.fit(data)
        for n in BATCHES:
            rows = rng.integers(0, data.states.shape[0], n)
            x = torch.as_tensor(data.states[rows])
            u = torch.as_tensor(data.actions[rows % data.actions.shape[0]])
            slow = name == "gp"  # ~1e3 samples/s: a few repeats suffice
            call = functools.partial(model.predict, x, u)
            seconds = measure(call, repeats=3 if slow else repeats, warmup=1 if slow else 2)["median_s"]
            results[f"{name}.N{n}"] = n / seconds
    return results
