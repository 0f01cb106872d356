"""Plots of dynamics models: predicted vs true trajectories diverging (the paper's Fig. 5), and k-step
error against k."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mjlearn.data import Dataset
from mjlearn.errors import DatasetError
from mjlearn.evaluation.figures import pyplot, save_figure
from mjlearn.evaluation.model_metrics import episode_open_loop, model_channels
from mjlearn.models.base import DynamicsModel


def plot_trajectories(
    models: Mapping[str, DynamicsModel],
    data: Dataset,
    path: str | os.PathLike[str],
    horizon: int = 50,
    episode: int = 0,
    start: int = 0,
    title: str = "",
) -> Path:
    """Fig. 5: true and open-loop predicted trajectories of every variable from one start point.

    Each panel's range is the true trajectory's, widened by its span on both sides: a model that
    diverges further leaves the frame instead of flattening the others.
    """
    plt = pyplot()
    _, observations, actions = data.episode(episode)
    start = max([start, *(m.action_delay for m in models.values())])  # see episode_open_loop
    horizon = min(horizon, actions.shape[0] - start)
    if horizon < 1:
        raise DatasetError(f"episode {episode} has no steps after {start}")
    variables = data.variables
    units = data.meta.units
    dt = data.meta.control_dt or 1.0
    time_ms = (start + np.arange(horizon + 1)) * dt * 1e3
    true = observations[start : start + horizon + 1]
    columns = 3 if len(variables) % 3 == 0 else 4
    rows = int(np.ceil(len(variables) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 2.3 * rows), sharex=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for name, colour in zip(models, colours):
        channels = model_channels(models[name], data, episode)
        predicted = episode_open_loop(models[name], observations, actions, start, horizon, channels)
        for i, ax in enumerate(axes.flat[: len(variables)]):
            ax.plot(time_ms, _display(predicted[:, i], variables[i]), color=colour, lw=1.3, label=name)
    for i, ax in enumerate(axes.flat):
        if i >= len(variables):
            ax.set_visible(False)
            continue
        shown = _display(true[:, i], variables[i])
        ax.plot(time_ms, shown, color="black", lw=2.0, ls="--", label="true")
        span = max(np.ptp(shown), 1e-3 * abs(shown).max(), 1e-12)
        ax.set_ylim(shown.min() - span, shown.max() + span)  # a diverging model leaves the frame
        unit = "deg" if variables[i] in ("roll", "pitch", "yaw") else units[i]
        ax.set_title(f"{variables[i]} [{unit}]", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [ms]", fontsize=8)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle(
        title or f"{data.robot}: open-loop prediction from the true actions (episode {episode})",
        fontsize=10,
        x=0.02,
        ha="left",
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_figure(fig, path)


def _display(values: np.ndarray, name: str) -> np.ndarray:
    """Angles in degrees, unwrapped so a crossing of +-180 deg draws as a continuous line."""
    if name in ("roll", "pitch", "yaw"):
        return np.degrees(np.unwrap(values))
    return values


def off_scale(results: Mapping[str, dict], group: str, top: float) -> list[str]:
    """The models whose whole k-step curve of `group` lies above `top` (kstep.png's frame), in order."""
    return [
        name
        for name, result in results.items()
        if group in result["groups"]
        and all(v is None or not np.isfinite(v) or v > top for v in result["groups"][group])
        and any(v is not None and np.isfinite(v) for v in result["groups"][group])
    ]


def plot_kstep(
    results: Mapping[str, dict],
    path: str | os.PathLike[str],
    title: str = "",
    styles: Mapping[str, dict] | None = None,
    top: float | None = None,
) -> Path:
    """k-step normalised MSE vs k per variable group, one line per model (results from `kstep`).

    `styles`: matplotlib line keywords per model (colour, linestyle); `top`: the y axis's upper
    limit, so that a model far off leaves the frame instead of flattening the others.
    """
    plt = pyplot()
    groups = list(dict.fromkeys(g for r in results.values() for g in r["groups"]))
    columns = min(4, len(groups))
    rows = int(np.ceil(len(groups) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.8 * columns, 3.2 * rows), squeeze=False, sharey=True)
    for ax, group in zip(axes.flat, groups):
        for name, result in results.items():
            if group in result["groups"]:
                style = {"lw": 1.6, **(styles or {}).get(name, {})}
                ax.plot(result["k"], result["groups"][group], label=name, **style)
        ax.axhline(1.0, color="grey", lw=1.0, ls=":")
        ax.set_yscale("log")
        ax.set_title(group, fontsize=10)
        ax.set_xlabel("prediction steps k", fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(groups) :]:
        ax.set_visible(False)
    if top is not None:  # the axes share y: one range for all, from the lowest value drawn
        values = [v for r in results.values() for curve in r["groups"].values() for v in curve]
        positive = [v for v in values if v is not None and np.isfinite(v) and v > 0]
        axes[0, 0].set_ylim(min(positive, default=top / 10) / 1.5, top)
        for ax, group in zip(axes.flat, groups):  # say who left the frame, not only the legend
            if above := off_scale(results, group, top):
                ax.text(
                    0.02,
                    0.97,
                    "above the frame: " + ", ".join(above),
                    transform=ax.transAxes,
                    fontsize=7,
                    va="top",
                    color="0.3",
                )
    axes[0, 0].set_ylabel("MSE / var(true k-step change)", fontsize=8)
    axes[0, 0].legend(fontsize=7 if len(results) > 8 else 8, ncol=2 if len(results) > 8 else 1)
    fig.suptitle(
        title or "open-loop k-step error (dotted: as good as predicting the mean change)",
        fontsize=10,
        x=0.02,
        ha="left",
    )
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return save_figure(fig, path)
