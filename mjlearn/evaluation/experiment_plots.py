"""Plots of experiments: a comparison grid's success and RMS, and the hyperparameter sweep (Fig. 6)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mjlearn.evaluation.figures import pyplot, save_figure
from mjlearn.mpc.dynamics import ORACLE


def plot_comparison(path: Path, rows: list[dict]) -> Path:
    """Success rate (95 % Wilson interval) and position RMS (median, IQR over successful seeds) per
    model x planner (x controller), one column of panels per robot; rows are a study's summary rows."""
    plt = pyplot()
    robots = list(dict.fromkeys(r["axes"]["robot"] for r in rows))
    fig, axes = plt.subplots(2, len(robots), figsize=(5.5 * len(robots), 6.5), squeeze=False)
    for column, robot in enumerate(robots):
        mine = [r for r in rows if r["axes"]["robot"] == robot]
        labels = [_label(r["axes"]) for r in mine]
        x = np.arange(len(mine))
        colours = ["tab:gray" if r["axes"]["model"] == ORACLE else "tab:blue" for r in mine]
        rate = np.array([r["success_rate"] for r in mine])
        low, high = np.array([r["success_ci95"] for r in mine]).T
        axes[0, column].bar(x, rate, yerr=[rate - low, high - rate], color=colours, capsize=3)
        axes[0, column].set_ylim(0, 1.05)
        axes[0, column].set_ylabel("success rate (95 % interval)")
        axes[0, column].set_title(robot)
        rms = [r["pos_rms_m"] for r in mine]
        median = np.array([s["median"] if s["n"] else np.nan for s in rms]) * 100
        q1 = np.array([s["q1"] if s["n"] else np.nan for s in rms]) * 100
        q3 = np.array([s["q3"] if s["n"] else np.nan for s in rms]) * 100
        axes[1, column].bar(x, median, yerr=[median - q1, q3 - median], color=colours, capsize=3)
        axes[1, column].set_ylabel("position RMS (cm), successes")
        for ax in axes[:, column]:
            ax.set_xticks(x, labels, fontsize=8)
            ax.grid(axis="y", alpha=0.3)
    title = "Learned models vs the oracle (grey): success k/n, median RMS with IQR"
    fig.suptitle(title if len(robots) > 1 else title.replace(": ", ":\n"))  # one column: two lines
    fig.tight_layout()
    return save_figure(fig, path)


def _label(row: dict) -> str:
    """model / planner, and the controller when a policy flew (a bptt policy used no planner)."""
    controller = row.get("controller", "mpc")
    if controller == "mpc":
        return f"{row['model']}\n{row['planner']}"
    if controller == "bptt":
        return f"{row['model']}\nbptt"
    return f"{row['model']}\n{row['planner']}\n{controller}"


def plot_sweep(result: dict, path: str | os.PathLike[str]) -> Path:
    """Four panels as in Fig. 6: validation and test loss against each swept setting."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    labels = {
        "layers": "a) hidden layers",
        "hidden": "b) hidden units",
        "lr": "c) learning rate",
        "epochs": "d) epochs",
    }
    for ax, panel in zip(axes, result["panels"]):
        rows = result["panels"][panel]
        for curve in dict.fromkeys(r["curve"] for r in rows):
            chosen = [r for r in rows if r["curve"] == curve]
            values = [r["value"] for r in chosen]
            suffix = f" ({curve})" if curve else ""
            line = ax.plot(values, [r["val_loss"] for r in chosen], "o-", label=f"validation{suffix}")[0]
            ax.plot(
                values,
                [r["test_loss"] for r in chosen],
                "s--",
                color=line.get_color(),
                alpha=0.7,
                label=f"test{suffix}",
            )
        if panel in ("lr", "hidden"):
            ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(labels[panel], fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ticks = sorted({r["value"] for r in rows})
        ax.set_xticks(ticks, [f"{v:g}" for v in ticks], fontsize=8, minor=False)
        ax.set_xticks([], minor=True)
    axes[0].set_ylabel("one-step MSE / var(training change)", fontsize=8)
    config = result["config"]
    fig.suptitle(
        f"MLP hyperparameters on {config['robot']} noisy-PID flights "
        f"({result['episodes']['train']} training episodes of {config['steps']} steps)",
        fontsize=10,
        x=0.01,
        ha="left",
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_figure(fig, path)
