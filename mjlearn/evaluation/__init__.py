"""Evaluation: how good a model is on held-out data, how well a flight held its task, and every plot.

- `model_metrics`: one-step and k-step errors, calibration, open-loop prediction;
- `flight_metrics`: a flown trajectory against the task (position RMS, tilt, success);
- `model_plots`, `flight_plots`, `experiment_plots`: the figures, drawn headless (`figures`).
"""

from __future__ import annotations

from mjlearn.evaluation import flight_plots
from mjlearn.evaluation.flight_metrics import flight_metrics
from mjlearn.evaluation.model_metrics import (
    GROUPS,
    calibration,
    difference,
    episode_open_loop,
    evaluate,
    format_one_step,
    kstep,
    kstep_data,
    mean_of,
    normalised,
    one_step,
    open_loop,
    open_loop_batch,
    variable_groups,
)
from mjlearn.evaluation.model_plots import plot_kstep, plot_trajectories

__all__ = [
    "GROUPS",
    "calibration",
    "difference",
    "episode_open_loop",
    "evaluate",
    "flight_metrics",
    "flight_plots",
    "format_one_step",
    "kstep",
    "kstep_data",
    "mean_of",
    "normalised",
    "one_step",
    "open_loop",
    "open_loop_batch",
    "plot_kstep",
    "plot_trajectories",
    "variable_groups",
]
