"""Matplotlib for every plot: the headless backend chosen on first use, figures saved atomically."""

from __future__ import annotations

import os
from pathlib import Path

from mjlearn.core.fileio import atomic_write

DPI = 110


def pyplot():
    """matplotlib.pyplot on the Agg backend, chosen here (not at import) so importing mjlearn leaves a
    user's backend alone until mjlearn draws."""
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike[str]) -> Path:
    """Write `fig` as a PNG at `path` atomically and close it; returns the path."""
    path = Path(path)
    with atomic_write(path) as handle:
        fig.savefig(handle, format="png", dpi=DPI)
    pyplot().close(fig)
    return path
