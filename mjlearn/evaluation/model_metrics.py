"""Honest evaluation of dynamics models on held-out episodes.

- one-step error per variable, as normalised MSE = MSE / variance of the true change (1 = no better
  than predicting the average change; predicting no change scores >= 1);
- k-step open-loop error: from many start points in test episodes the model is fed the true actions
  and its own predictions for k steps; normalised by the variance of the true k-step change, so k = 1
  is the one-step error (a better one-step model need not be a better k-step model);
- calibration of predicted variance (ensemble, GP): the fraction of true next states within 1 and 2
  predicted standard deviations (0.683 and 0.954 for a calibrated Gaussian) and the mean z^2 (1);
Variables whose true change is pure rounding (see models.features.informative) are reported as None
and left out of averages. States are accumulated in float64. A model with history is fed each step's
true window (mjlearn.data.history); in k-step rollouts the window starts from the true rows before the
start point and then shifts through the model's own predictions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from mjlearn.data import Dataset
from mjlearn.data.history import window_at
from mjlearn.errors import ConfigError, DatasetError
from mjlearn.models.base import DynamicsModel
from mjlearn.models.features import informative
from mjlearn.robots.state import STATE_NAMES, wrap_angle

GROUPS = {
    "position": STATE_NAMES[0:3],
    "velocity": STATE_NAMES[3:6],
    "attitude": STATE_NAMES[6:9],
    "rates": STATE_NAMES[9:12],
    "accelerometer": ("ax", "ay", "az"),
    "gyro": ("gx", "gy", "gz"),
}


def variable_groups(variables: Sequence[str]) -> dict[str, list[str]]:
    """Variables by group: the 12-state's four, the IMU's two, any other name on its own."""
    groups: dict[str, list[str]] = {}
    for name in variables:
        group = next((g for g, members in GROUPS.items() if name in members), name)
        groups.setdefault(group, []).append(name)
    return groups


def difference(a: np.ndarray, b: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """a - b in float64, with the `angles` columns wrapped into [-pi, pi)."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    diff[..., angles] = wrap_angle(diff[..., angles])
    return diff


def normalised(mse: np.ndarray, change: np.ndarray) -> list[float | None]:
    """MSE / variance of `change` per column; None where the change is pure rounding."""
    variance = change.var(axis=0)
    keep = informative(np.sqrt(variance))
    return [float(m / v) if k else None for m, v, k in zip(mse, variance, keep)]


def mean_of(values: Sequence[float | None]) -> float | None:
    """The mean of the values that are not None (None when none is)."""
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def one_step(model: DynamicsModel, data: Dataset, reference: Dataset | None = None) -> dict:
    """Held-out one-step errors per variable: nmse, mse and the predict-no-change baseline's nmse.

    The variance normalising the MSE is that of `data`'s true change, or of `reference`'s (the
    training split, say) so that errors on several splits share one scale.
    """
    t = model.transitions(data)
    predicted = _predict(model, t.x, t.u, t.context).cpu().numpy()
    error = difference(predicted, t.x + t.dx, model.angles)
    mse = (error**2).mean(0)
    scale = t.dx if reference is None else model.transitions(reference).dx
    nmse = normalised(mse, scale)
    zero = normalised((t.dx**2).mean(0), scale)
    names = model.variables
    return {
        "n": int(t.x.shape[0]),
        "nmse": dict(zip(names, nmse)),
        "mse": dict(zip(names, mse.tolist())),
        "zero_change_nmse": dict(zip(names, zero)),
        "mean_nmse": mean_of(nmse),
        "zero_change_mean_nmse": mean_of(zero),
    }


def _predict(model: DynamicsModel, x: np.ndarray, inputs: np.ndarray, context: np.ndarray) -> torch.Tensor:
    """One step from transitions' x, inputs (the actions, then the model's channels) and windows."""
    x, inputs = torch.as_tensor(x), torch.as_tensor(inputs)
    a = model.n_actions
    channels = inputs[:, a:] if model.channels else None
    return model.predict(x, inputs[:, :a], context=context, channels=channels)


@torch.no_grad()
def open_loop_batch(
    model: DynamicsModel, x0, actions, member=None, context=None, channels=None
) -> np.ndarray:
    """Open-loop prediction: (N, d) starts and (N, T, nu) actions -> (N, T + 1, d) states, float64.

    `context`: the (N, K, d + 4) history windows of the starts, for a model with history (None: the
    starts have no past); the window then shifts through the predictions. `channels` (N, T, k): the
    model's channels at each step (default: their training medians). The model's own `open_loop`
    (what one step hands the next, such as the physics model's motor activations, carried along).
    """
    x = torch.as_tensor(np.asarray(x0, np.float64), device=model.device)
    actions = torch.as_tensor(np.asarray(actions, np.float64), device=model.device)
    if not model.history or context is None:
        context = None
    else:
        context = torch.as_tensor(np.asarray(context, np.float64), device=model.device)
    if channels is not None:
        channels = torch.as_tensor(np.asarray(channels, np.float64), device=model.device)
    return model.open_loop(x, actions, member, context, channels).cpu().numpy()


def open_loop(
    model: DynamicsModel, x0: np.ndarray, actions: np.ndarray, context=None, channels=None
) -> np.ndarray:
    """One trajectory: (d,) start and (T, nu) actions -> (T + 1, d) predicted states, start included;
    `context` the start's (K, d + 4) history window, for a model with history; `channels` (T, k)."""
    context = None if context is None else np.asarray(context)[None]
    channels = None if channels is None else np.asarray(channels)[None]
    return open_loop_batch(
        model, np.asarray(x0)[None], np.asarray(actions)[None], context=context, channels=channels
    )[0]


def episode_open_loop(
    model: DynamicsModel, observations, actions, start: int, horizon: int, channels=None
) -> np.ndarray:
    """Open-loop prediction from step `start` of one episode along its true actions, fed the true
    history window before `start` (mjlearn.data.history) and the episode's (T + 1, k) `channels` for a
    model that takes some: (horizon + 1, d) states, start included.

    `actions` are the decided ones (as recorded); a model fitted with an action delay L is fed the
    ones that acted in each step (decided L steps before), so `start` must be >= L (ConfigError).
    """
    delay = model.action_delay
    if start < delay:
        raise ConfigError(
            f"an open-loop prediction for a model with action delay {delay} starts at step >= {delay} "
            f"(the actions acting before are not in the data), got {start}"
        )
    if delay:
        observations, actions = observations[delay:], actions[: actions.shape[0] - delay]
        channels = None if channels is None else channels[delay:]
        start -= delay
    context = window_at(observations, actions, start, model.history) if model.history else None
    steps = None if channels is None else channels[start : start + horizon]
    return open_loop(model, observations[start], actions[start : start + horizon], context, steps)


def model_channels(model: DynamicsModel, data: Dataset, episode: int) -> np.ndarray | None:
    """(T + 1, k) values of the model's channels along one episode (None for a model without any)."""
    if not model.channels:
        return None
    model.transitions(data)  # checks that the data has them
    columns = [data.meta.channels.index(c) for c in model.channels]
    return data.episode_channels(episode)[:, columns]


def _windows(
    data: Dataset, horizon: int, n_starts: int, seed: int, model: DynamicsModel | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """True (N, H + 1, d) observation windows, their (N, H, 4) actions, the (N, K, d + 4) history
    windows of the start points and the (N, H, k) model channels, from random start points
    (H = horizon, K = the model's history, k its channels)."""
    candidates = [(e, t) for e in range(data.n_episodes) for t in range(int(data.lengths[e]) - horizon + 1)]
    if not candidates:
        raise DatasetError(f"no test episode has {horizon} steps; use a shorter horizon")
    rng = np.random.default_rng(seed)
    picks = rng.choice(len(candidates), size=min(n_starts, len(candidates)), replace=False)
    windows, actions, contexts, channels = [], [], [], []
    history = 0 if model is None else model.history
    columns = [data.meta.channels.index(c) for c in model.channels] if model is not None else []
    for i in sorted(picks):
        e, t = candidates[i]
        _, observations, acts = data.episode(e)
        windows.append(observations[t : t + horizon + 1])
        actions.append(acts[t : t + horizon])
        contexts.append(window_at(observations, acts, t, history))
        if columns:  # the caller checked that the data hold them (model.transitions)
            channels.append(data.episode_channels(e)[t : t + horizon, columns])
    return np.stack(windows), np.stack(actions), np.stack(contexts), np.stack(channels) if channels else None


def kstep_data(
    model: DynamicsModel, data: Dataset, horizon: int, shorten: bool = True
) -> tuple[Dataset, int]:
    """The data as `kstep` judges `model` on it (each step with the action that acted in it) and the
    horizon it uses: `horizon`, cut to the longest episode when `shorten`.

    Raises ConfigError for a horizon < 1, or one that leaves fewer than two start points with the
    horizon ahead of them (the error is normalised by the spread of their true changes), naming the
    longest horizon that has two; DatasetError for data of another robot or variables."""
    if horizon < 1:
        raise ConfigError(f"horizon must be >= 1, got {horizon}")
    model.transitions(data)  # checks robot and variables
    data = model.aligned(data)
    lengths = np.sort(data.lengths)
    if shorten:
        horizon = min(horizon, int(lengths[-1]))
    starts = start_points(lengths, horizon)
    if starts < 2:
        # the longest horizon with two start points: two in the longest episode, or one in each of two
        usable = max(int(lengths[-1]) - 1, int(lengths[-2]) if lengths.size > 1 else 0)
        delay = f" (after {model.action_delay} step(s) of action delay)" if model.action_delay else ""
        raise ConfigError(
            f"--horizon {horizon}: the test data's episodes{delay} hold {starts} start point(s) with {horizon} "
            f"steps ahead, and the k-step error needs 2; use a horizon of at most {usable}"
        )
    return data, horizon


DEFAULT_HORIZON = 50  # the longest k a default horizon reaches
DEFAULT_MIN_STARTS = 20  # start points a default horizon leaves, where the data allow


def start_points(lengths: np.ndarray, horizon: int) -> int:
    """Start points with `horizon` steps ahead inside episodes of the given lengths."""
    return int(np.maximum(np.asarray(lengths) - horizon + 1, 0).sum())


def default_horizon(
    model: DynamicsModel, data: Dataset, longest: int = DEFAULT_HORIZON, min_starts: int = DEFAULT_MIN_STARTS
) -> tuple[int, str]:
    """The horizon that fits the data met, and a line saying why: the longest k <= `longest` that leaves
    `min_starts` start points, or on data too short for that, the longest that leaves 2 (what the
    k-step error needs). Short real episodes cannot carry a long fixed horizon. Raises ConfigError for
    data with no such horizon (fewer than two steps in all); DatasetError as `kstep_data`."""
    model.transitions(data)  # checks robot and variables
    lengths = model.aligned(data).lengths
    for needed in (min_starts, 2):
        fitting = [h for h in range(1, longest + 1) if start_points(lengths, h) >= needed]
        if fitting:
            horizon = max(fitting)
            reason = "" if horizon == longest else f", the longest with {needed} start points in the data"
            return horizon, f"horizon {horizon} (default: at most {longest}{reason}; --horizon sets it)"
    raise ConfigError(
        f"the data hold {start_points(lengths, 1)} step(s) a model can be judged on, and the k-step error needs 2"
    )


def kstep(model: DynamicsModel, data: Dataset, horizon: int = 50, n_starts: int = 200, seed: int = 0) -> dict:
    """Open-loop k-step error for k = 1..horizon, per variable and per group (see module docstring)."""
    if n_starts < 2:  # the error is normalised by the spread of the true changes over the starts
        raise ConfigError(f"the k-step error needs at least 2 start points, got {n_starts}")
    data, horizon = kstep_data(model, data, horizon)
    true, actions, context, channels = _windows(data, horizon, n_starts, seed, model)
    predicted = open_loop_batch(model, true[:, 0], actions, context=context, channels=channels)
    error = difference(predicted[:, 1:], true[:, 1:], model.angles)  # (N, K, d)
    change = difference(true[:, 1:], true[:, :1], model.angles)
    nmse = np.array(
        [
            [np.nan if v is None else v for v in normalised((error[:, k] ** 2).mean(0), change[:, k])]
            for k in range(horizon)
        ]
    )  # (K, d)
    rmse = np.sqrt((error**2).mean(0))
    names = model.variables
    groups = {
        group: np.nanmean(nmse[:, [names.index(v) for v in members]], axis=1).tolist()
        for group, members in variable_groups(names).items()
        if not np.all(np.isnan(nmse[:, [names.index(v) for v in members]]))
    }
    return {
        "model": model.name,
        "horizon": horizon,
        "n_starts": int(true.shape[0]),
        "k": list(range(1, horizon + 1)),
        "nmse": {v: [None if np.isnan(e) else float(e) for e in nmse[:, i]] for i, v in enumerate(names)},
        "rmse": {v: rmse[:, i].tolist() for i, v in enumerate(names)},
        "groups": groups,
    }


def calibration(model: DynamicsModel, data: Dataset) -> dict:
    """How well predicted variances match one-step errors (meaningful for ensemble and GP)."""
    t = model.transitions(data)
    inputs = torch.as_tensor(t.u)
    a = model.n_actions
    mean, variance = model.predict_with_variance(
        torch.as_tensor(t.x), inputs[:, :a], t.context, channels=inputs[:, a:] if model.channels else None
    )
    error = difference(mean.cpu().numpy(), t.x + t.dx, model.angles)
    variance = variance.cpu().numpy()
    keep = informative(t.dx.std(0)) & np.all(variance > 0, axis=0)
    if not keep.any():
        return {"calibrated_variables": [], "within_1sigma": None, "within_2sigma": None, "mean_z2": None}
    z = error[:, keep] / np.sqrt(variance[:, keep])
    names = [v for v, k in zip(model.variables, keep) if k]
    return {
        "calibrated_variables": names,
        "within_1sigma": float(np.mean(np.abs(z) < 1)),
        "within_2sigma": float(np.mean(np.abs(z) < 2)),
        "mean_z2": float(np.mean(z**2)),
        "per_variable": {
            v: {
                "within_1sigma": float(np.mean(np.abs(z[:, i]) < 1)),
                "within_2sigma": float(np.mean(np.abs(z[:, i]) < 2)),
                "mean_z2": float(np.mean(z[:, i] ** 2)),
            }
            for i, v in enumerate(names)
        },
    }


def evaluate(
    model: DynamicsModel, data: Dataset, horizon: int = 50, n_starts: int = 200, seed: int = 0
) -> dict:
    """One-step, k-step and (for models with variance) calibration results in one record."""
    result = {"one_step": one_step(model, data), "kstep": kstep(model, data, horizon, n_starts, seed)}
    if model.has_variance:
        result["calibration"] = calibration(model, data)
    return result


def format_one_step(metrics: dict, title: str) -> str:
    """A table of per-variable one-step normalised MSE and the predict-no-change baseline."""
    lines = [f"{title}: one-step normalised MSE (MSE / var of true change; no-change baseline)"]
    for name, value in metrics["nmse"].items():
        zero = metrics["zero_change_nmse"][name]
        text = "constant" if value is None else f"{value:10.4g}   ({zero:.3g})"
        lines.append(f"  {name:>14s} {text}")
    if metrics["mean_nmse"] is not None:
        lines.append(
            f"  {'mean':>14s} {metrics['mean_nmse']:10.4g}   ({metrics['zero_change_mean_nmse']:.3g})"
        )
    return "\n".join(lines)
