"""Plots of a flight: states and inputs over time (the paper's Fig. 2), and predicted against flown."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjlearn.evaluation.figures import pyplot, save_figure
from mjlearn.robots import Robot


def _length_unit(robot: Robot) -> tuple[float, str]:
    """Millimetres for centimetre-sized robots, centimetres otherwise."""
    return (1e3, "mm") if robot.param("length_scale") < 0.02 else (1e2, "cm")


def _force_unit(robot: Robot) -> tuple[float, str]:
    return (1e3, "mN") if robot.ctrl_high.max() < 0.01 else (1.0, "N")


def thrust_frame(robot: Robot, actions: np.ndarray) -> tuple[float, float, bool]:
    """(low, high) of the thrust panel, in newtons, and whether the limit is inside it: it is when the
    thrusts come near it; else (Menagerie's X2: a 13 N limit over 3.2 N of hover) the frame holds the
    thrusts and the hover line alone, which the limit's line would flatten."""
    limit = float(robot.ctrl_high.max())
    shown = np.concatenate([np.ravel(actions), robot.hover_thrust])
    low, high = float(shown.min()), float(shown.max())
    pad = 0.06 * max(high - low, 0.05 * limit)  # a constant thrust still gets a frame
    near = limit <= high + 0.5 * (high - low)
    return low - pad, (limit if near else high) + pad, near


def plot_flight(
    path: Path,
    robot: Robot,
    states: np.ndarray,
    actions: np.ndarray,
    target: np.ndarray,
    title: str,
    reference: np.ndarray | None = None,
) -> None:
    """Position error, attitude, body velocity and thrust inputs over time; with a tracking task's
    `reference` ((T+1, 3), the reference at each state) the error is from it, and a third row draws the
    reference against the flown path in x-y and over time."""
    plt = pyplot()
    t = np.arange(states.shape[0]) * robot.control_dt
    length, length_unit = _length_unit(robot)
    rows = 2 if reference is None else 3
    fig, grid = plt.subplots(rows, 2, figsize=(11, 3.25 * rows))
    axes = grid[:2]
    for ax in axes.flat[:-1]:  # the time panels share their axis (the x-y panel below has its own)
        ax.sharex(axes[1, 1])
    colours = ("tab:red", "tab:green", "tab:blue", "tab:purple")
    goal = np.broadcast_to(
        np.asarray(target if reference is None else reference, float), states[:, 0:3].shape
    )
    for i, name in enumerate(("x", "y", "z")):
        axes[0, 0].plot(t, (states[:, i] - goal[:, i]) * length, color=colours[i], label=name)
    axes[0, 0].set_ylabel(
        f"position error ({length_unit})" + ("" if reference is None else ", from the reference")
    )
    for i, name in enumerate(("roll", "pitch", "yaw")):
        axes[0, 1].plot(t, np.rad2deg(np.unwrap(states[:, 6 + i])), color=colours[i], label=name)
    axes[0, 1].set_ylabel("attitude (deg)")
    for i, name in enumerate(("vx", "vy", "vz")):
        axes[1, 0].plot(t, states[:, 3 + i] * length, color=colours[i], label=name)
    axes[1, 0].set_ylabel(f"body velocity ({length_unit}/s)")
    _thrust_panel(axes[1, 1], t, robot, actions, colours)
    if reference is not None:
        _reference_panels(grid[2], t, states, goal, colours)
    _legends_above(grid.flat)
    for ax in (*axes[1], *([grid[2, 1]] if reference is not None else [])):
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def _thrust_panel(thrust, t: np.ndarray, robot: Robot, actions: np.ndarray, colours) -> None:
    """Each actuator's thrust over time against the hover thrust (and the limit when the thrusts come
    near it, `thrust_frame`); a long flight as moving means over its raw spread in grey."""
    force, force_unit = _force_unit(robot)
    window = max(1, actions.shape[0] // 100)  # long flights: the raw spread in grey, moving means on top
    if window > 1:
        low, high = actions.min(axis=1) * force, actions.max(axis=1) * force
        thrust.fill_between(t[:-1], low, high, step="post", color="0.8", lw=0, label="raw range")
    for i in range(actions.shape[1]):  # one colour per actuator (matplotlib's cycle beyond four)
        raw, colour = actions[:, i] * force, colours[i] if i < len(colours) else f"C{i}"
        if window == 1:
            thrust.step(t[:-1], raw, where="post", color=colour, lw=0.8, label=f"u{i + 1}")
            continue
        mean = np.convolve(raw, np.ones(window) / window, mode="valid")
        centred = t[(window - 1) // 2 :][: mean.size]
        thrust.plot(centred, mean, color=colour, lw=1.2, label=f"u{i + 1}")
    thrust.axhline(robot.hover_thrust.mean() * force, color="k", ls="--", lw=0.8, label="hover")
    low, high, with_limit = thrust_frame(robot, actions)
    if with_limit:
        thrust.axhline(robot.ctrl_high.max() * force, color="k", ls=":", lw=0.8, label="limit")
    thrust.set_ylim(low * force, high * force)
    thrust.set_ylabel(f"thrust ({force_unit})" + (f", {window}-step means" if window > 1 else ""))


def _legends_above(axes) -> None:
    """A grid and a one-row legend above each panel, never over the traces."""
    for ax in axes:
        ax.grid(alpha=0.3)
        entries = len(ax.get_legend_handles_labels()[0])
        ax.legend(
            loc="lower left",
            bbox_to_anchor=(0.0, 1.0),
            fontsize=8,
            ncol=max(1, entries),
            frameon=False,
            handlelength=1.5,
            handletextpad=0.4,
            columnspacing=1.0,
        )


def _reference_panels(row, t: np.ndarray, states: np.ndarray, reference: np.ndarray, colours) -> None:
    """The flown path against the reference: x-y (equal axes, metres) and x, y over time."""
    plane, timeline = row
    plane.plot(reference[:, 0], reference[:, 1], "k--", lw=1.0, label="reference")
    plane.plot(states[:, 0], states[:, 1], color="tab:orange", lw=1.0, label="flown")
    plane.plot(states[0, 0], states[0, 1], "o", color="tab:orange", ms=4, label="start")
    plane.set_xlabel("x (m)")
    plane.set_ylabel("y (m)")
    plane.set_aspect("equal", adjustable="datalim")
    for i, name in enumerate(("x", "y")):
        timeline.plot(t, states[:, i], color=colours[i], lw=1.0, label=f"{name} flown")
        timeline.plot(t, reference[:, i], color=colours[i], ls="--", lw=1.0, label=f"{name} reference")
    timeline.set_ylabel("position (m)")


def plot_prediction(
    path: Path,
    robot: Robot,
    variables: tuple[str, ...],
    flown: np.ndarray,
    predictions: list[tuple[int, np.ndarray]],
    title: str,
) -> None:
    """Flown trajectory, as the model's sensors measured it, with open-loop model predictions branching
    from several start steps (Fig. 5)."""
    plt = pyplot()
    shown = [v for v in ("x", "z", "roll", "pitch", "vx", "wx") if v in variables][:4] or list(variables[:4])
    t = np.arange(flown.shape[0]) * robot.control_dt
    length, length_unit = _length_unit(robot)
    fig, axes = plt.subplots(len(shown), 1, figsize=(10, 2.2 * len(shown)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], shown):
        column = variables.index(name)
        scale, unit = (length, length_unit) if name in ("x", "y", "z") else (1.0, "")
        if name in ("roll", "pitch", "yaw"):
            scale, unit = 180 / np.pi, "deg"
        ax.plot(t, flown[:, column] * scale, color="k", lw=1.2, label="flown, as measured")
        # the frame is the flown range widened by its own span each side: a prediction that runs away
        # (an open loop on an unstable flyer does) leaves it instead of flattening the flown line
        low, high = np.nanmin(flown[:, column]) * scale, np.nanmax(flown[:, column]) * scale
        pad = max(high - low, 1e-9)
        ax.set_ylim(low - pad, high + pad)
        for n, (start, predicted) in enumerate(predictions):
            steps = np.arange(start, start + predicted.shape[0]) * robot.control_dt
            ax.plot(
                steps,
                predicted[:, column] * scale,
                color="tab:orange",
                lw=1.0,
                alpha=0.9,
                label="model, open loop" if n == 0 else None,
            )
            ax.plot(steps[0], predicted[0, column] * scale, "o", color="tab:orange", ms=3)
        ax.set_ylabel(f"{name} ({unit})" if unit else name)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
