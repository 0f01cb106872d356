"""A study's figures: success rate (and position RMS) against each numeric axis, and a heatmap.

Rows are a study's summary rows: `axes` (the axis values a combination depends on), `success_rate`,
`success_ci95`, `pos_rms_m` quartiles and `explore_seconds`. `explore_episodes` is drawn against the
seconds of exploration flight it asks for (episodes x steps x control step: robots' episodes differ).
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np

from mjlearn.evaluation.figures import pyplot, save_figure

DATA_AXIS = "explore_episodes"  # drawn against the data's seconds of flight


def _text(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _label(axes: dict, names: bool = False) -> str:
    """Axis values for a legend (names=True: FIELD=VALUE, for a panel title)."""
    texts = [f"{k}={_text(v)}" if names else _text(v) for k, v in axes.items()]
    return ", ".join(texts) or "all"


def _x(row: dict, field: str) -> float:
    return row["explore_seconds"] if field == DATA_AXIS else row["axes"][field]


def _scale_x(ax, values: list[float]) -> None:
    """Log where the positive values span a decade or more (symmetric-log when zero is among them),
    ticked at the values themselves."""
    from matplotlib.ticker import NullFormatter, NullLocator

    positive = [v for v in values if v > 0]
    if len(positive) >= 2 and max(positive) / min(positive) >= 10:
        if len(positive) < len(values):
            ax.set_xscale("symlog", linthresh=min(positive))
        else:
            ax.set_xscale("log")
    ticks = sorted(set(values))
    ax.set_xticks(ticks, [f"{v:.3g}" for v in ticks])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _groups(rows: list[dict], field: str) -> tuple[dict, dict]:
    """Rows that depend on `field`, by the values of their other axes, and those that do not."""
    lines: dict[tuple, list[dict]] = {}
    references: dict[tuple, dict] = {}
    for row in rows:
        key = tuple((f, v) for f, v in row["axes"].items() if f != field)
        if field in row["axes"]:
            lines.setdefault(key, []).append(row)
        else:
            references[key] = row
    return lines, references


def _draw_line(top, bottom, x: np.ndarray, group: list[dict], colour: str, label: str) -> None:
    """One combination: success with its interval band (top), RMS median with its IQR band (bottom)."""
    low, high = zip(*(r["success_ci95"] for r in group))
    top.plot(x, [r["success_rate"] for r in group], "o-", color=colour, label=label)
    top.fill_between(x, low, high, color=colour, alpha=0.15, linewidth=0)
    flown = [(xi, r["pos_rms_m"]) for xi, r in zip(x, group) if r["pos_rms_m"]["n"]]
    if flown:
        rx = [xi for xi, _ in flown]
        bottom.plot(rx, [q["median"] * 100 for _, q in flown], "o-", color=colour, label=label)
        q1, q3 = [q["q1"] * 100 for _, q in flown], [q["q3"] * 100 for _, q in flown]
        bottom.fill_between(rx, q1, q3, color=colour, alpha=0.15, linewidth=0)


def _draw_reference(top, bottom, row: dict, colour: str, label: str) -> None:
    """A combination that does not depend on the axis (the oracle on data): dashed across the panel."""
    top.axhline(row["success_rate"], color=colour, linestyle="--", label=label)
    top.axhspan(*row["success_ci95"], color=colour, alpha=0.06)
    if row["pos_rms_m"]["n"]:
        bottom.axhline(row["pos_rms_m"]["median"] * 100, color=colour, linestyle="--", label=label)


def plot_curves(path: str | os.PathLike[str], rows: list[dict], numeric: list[str], title: str = "") -> Path:
    """Success rate with its 95 % interval (top) and position RMS median with its IQR over successful
    seeds (bottom) against each numeric axis, one line per combination of the other axes; combinations
    that do not depend on the axis (the oracle) are dashed horizontal references. Without numeric axes,
    the same two panels as bars per combination."""
    if not numeric:
        return _plot_bars(path, rows, title)
    plt = pyplot()
    fig, axes = plt.subplots(2, len(numeric), figsize=(6.4 * len(numeric), 7.5), squeeze=False, sharex="col")
    for column, field in enumerate(numeric):
        lines, references = _groups(rows, field)
        top, bottom = axes[0, column], axes[1, column]
        colours = (f"C{i % 10}" for i in itertools.count())
        xs: list[float] = []
        for key, group in lines.items():
            group = sorted(group, key=lambda r: _x(r, field))
            x = np.array([_x(r, field) for r in group], dtype=float)
            xs += list(x)
            _draw_line(top, bottom, x, group, next(colours), _label(dict(key)))
        for key, row in references.items():
            _draw_reference(top, bottom, row, next(colours), f"{_label(dict(key))} (any {field})")
        label = field
        if field == DATA_AXIS:  # drawn against seconds of flight: the episode counts in the label
            counts = sorted({r["axes"][field] for r in rows if field in r["axes"]})
            label = f"exploration data (s of flight; {field} {', '.join(map(_text, counts))})"
        for ax in (top, bottom):
            _scale_x(ax, xs)
            ax.set_xlabel(label)
            ax.grid(alpha=0.3, which="both")
        top.set_ylim(-0.03, 1.03)
        top.set_ylabel("success rate (95 % Wilson interval)")
        bottom.set_ylabel("position RMS, cm (median, IQR; successes)")
        drawn = [y for line in bottom.get_lines() for y in np.atleast_1d(line.get_ydata()) if y > 0]
        if drawn and max(drawn) / min(drawn) >= 10:
            bottom.set_yscale("log")
        against = "exploration data" if field == DATA_AXIS else field
        top.set_title(
            f"{title}: success against {against}" if title else f"success against {against}", fontsize=10
        )
        others = list(dict.fromkeys(f for key in [*lines, *references] for f, _ in key))
        if len(lines) + len(references) > 1:  # one line needs no legend ("all")
            top.legend(fontsize=7, title=", ".join(others) or None, title_fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def _plot_bars(path: str | os.PathLike[str], rows: list[dict], title: str) -> Path:
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(6.0, 0.9 * len(rows) + 2), 7.0))
    x = np.arange(len(rows))
    rate = np.array([r["success_rate"] for r in rows])
    low, high = np.array([r["success_ci95"] for r in rows]).T
    top.bar(x, rate, yerr=[rate - low, high - rate], capsize=3, color="tab:blue")
    top.set_ylim(0, 1.05)
    top.set_ylabel("success rate (95 % Wilson interval)")
    rms = [r["pos_rms_m"] for r in rows]
    median = np.array([s["median"] * 100 if s["n"] else np.nan for s in rms])
    q1 = np.array([s["q1"] * 100 if s["n"] else np.nan for s in rms])
    q3 = np.array([s["q3"] * 100 if s["n"] else np.nan for s in rms])
    bottom.bar(x, median, yerr=[median - q1, q3 - median], capsize=3, color="tab:green")
    top.set_title(title, fontsize=10)
    bottom.set_ylabel("position RMS, cm (median, IQR; successes)")
    for ax in (top, bottom):
        ax.set_xticks(x, [_label(r["axes"]).replace(", ", "\n") for r in rows], fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_heatmap(
    path: str | os.PathLike[str], rows: list[dict], pair: list[str], title: str = ""
) -> Path | None:
    """Success rate over two numeric axes (k/n in each square), one panel per combination of the others;
    None (and no file) when no combination depends on both."""
    plt = pyplot()
    x_field, y_field = pair
    both = [r for r in rows if x_field in r["axes"] and y_field in r["axes"]]
    panels: dict[tuple, list[dict]] = {}
    for row in both:
        key = tuple((f, v) for f, v in row["axes"].items() if f not in pair)
        panels.setdefault(key, []).append(row)
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels) + 1, 4.2), squeeze=False)
    for ax, (key, group) in zip(axes[0], panels.items()):
        xs = sorted({r["axes"][x_field] for r in group})
        ys = sorted({r["axes"][y_field] for r in group})
        grid = np.full((len(ys), len(xs)), np.nan)
        for row in group:
            i, j = ys.index(row["axes"][y_field]), xs.index(row["axes"][x_field])
            grid[i, j] = row["success_rate"]
            ax.text(j, i, f"{row['success']}/{row['seeds']}", ha="center", va="center", fontsize=8)
        image = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=8)
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=8)
        ax.set_xlabel(x_field)
        ax.set_ylabel(y_field)
        ax.set_title(_label(dict(key), names=True), fontsize=9)
    fig.colorbar(image, ax=axes[0].tolist(), label="success rate")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)
