"""`mjlearn calibrate` end to end: split the log by flight, identify on the training flights, judge on
the held-out ones, and write the twin MJCF, calibration.json and calibration.png."""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path

import numpy as np

from mjlearn.calibration.identify import CalibrationConfig, Fit, identify, kstep_nmse, warm_rows
from mjlearn.calibration.shooting import Shooter, nominal
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.core.fileio import write_json
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.robots import Robot
from mjlearn.sim.sensors import VARIABLES

HELD_OUT = 0.25  # fraction of the flights kept back


def split_flights(data: Dataset, seed: int = 0) -> tuple[Dataset, Dataset]:
    """(training, held-out) by whole flights; a simulated dataset's episodes are numbered as its
    flights first, so that both parts name the episodes of the file they came from."""
    if not data.meta.flights:
        data = data.select(range(data.n_episodes))
        data = dataclasses.replace(data, meta=data.meta.replace(flights=tuple(range(data.n_episodes))))
    train, held_out = data.split((1.0 - HELD_OUT, HELD_OUT), seed=seed)
    return train, held_out


def calibrate(
    robot: Robot, data: Dataset, out: Path, config: CalibrationConfig, seed: int = 0, progress=print
) -> dict:
    """Identify `robot` from `data` and write `out`/<robot>_twin.xml, calibration.json and
    calibration.png; returns the calibration record. Raises ConfigError for data it cannot use."""
    if data.meta.robot and data.meta.robot.removesuffix("_real") != robot.name.removesuffix("_real"):
        progress(f"note: the data is of {data.meta.robot}; calibrating {robot.name} to it")
    train, held_out = split_flights(data, seed)
    fit = identify(robot, train, config, progress)
    warm = warm_rows(config, data.meta.control_dt)
    before = kstep_nmse(robot, held_out, nominal(robot), warm, threads=config.threads)
    after = kstep_nmse(robot, held_out, fit.parameters, warm, threads=config.threads)
    record = _record(robot, data, train, held_out, fit, config, before, after)
    twin = out / f"{robot.name.removesuffix('_real')}_twin.xml"
    spec = twin_spec(robot, fit.parameters, fit.noise, fit.intervals, data.meta.control_dt)
    write_twin(spec, twin, _header(robot, record))
    write_json(out / "calibration.json", record)
    plot_heldout(robot, held_out, fit, warm, out / "calibration.png", config)
    return record


def _record(robot, data, train, held_out, fit: Fit, config, before, after) -> dict:
    p = fit.parameters
    return {
        "robot": robot.name,
        "robot_file": str(robot.xml_path),
        "data": str(data.meta.source_file or ""),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "config": dataclasses.asdict(config),
        "parameters": dataclasses.asdict(p),
        "intervals_95": fit.intervals,
        "noise": fit.noise,
        "latency_cost": {str(k): v for k, v in fit.latency_cost.items()},
        "training_windows": fit.windows,
        "flights": {
            "train": sorted(set(train.flight_ids.tolist())),
            "held_out": sorted(set(held_out.flight_ids.tolist())),
        },
        "kstep_nmse_held_out": {
            "nominal": {str(k): v for k, v in before.items()},
            "twin": {str(k): v for k, v in after.items()},
        },
    }


def _header(robot: Robot, record: dict) -> str:
    p = record["parameters"]
    return (
        f"{robot.name} calibrated by mjlearn calibrate ({record['created']}) from {record['data'] or 'a dataset'}: "
        f"thrust scale {np.round(p['thrust_scale'], 4).tolist()}, inertia scale "
        f"{np.round(p['inertia_scale'], 4).tolist()}, motor tau {p['motor_tau']:.4g} s, latency "
        f"{p['latency']} control steps, gyro bias {np.round(p['gyro_bias'], 4).tolist()} rad/s. "
        "Intervals, noise and the flights used: calibration.json beside this file."
    )


def plot_heldout(
    robot: Robot, held_out: Dataset, fit: Fit, warm: int, path: Path, config: CalibrationConfig
) -> None:
    """Predicted (nominal and twin, k rows ahead from each logged row) vs real over the held-out
    flights' first rows, one panel per variable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shooter = Shooter(robot, held_out, config.threads)
    k = config.k
    windows = shooter.windows(k, 1, warm=warm)
    if len(windows.start) == 0:
        raise ConfigError(f"the held-out flights hold no window of {k} airborne control steps to plot")
    windows = dataclasses.replace(windows, start=windows.start[:300])
    truth = shooter.truth(windows)[:, -1]
    lines = {"nominal MJCF": shooter.predict(nominal(robot), windows)[:, -1]}
    lines["twin"] = shooter.predict(fit.parameters, windows)[:, -1]
    names = shooter.variables
    figure, axes = plt.subplots(len(names), 1, figsize=(10, 1.6 * len(names)), sharex=True)
    for i, (axis, name) in enumerate(zip(np.atleast_1d(axes), names)):
        _panel(axis, name, truth[:, i], {label: values[:, i] for label, values in lines.items()})
    np.atleast_1d(axes)[-1].set_xlabel(
        f"held-out window, in log order (each point: the value {k} control steps after the window's start)"
    )
    figure.suptitle(
        f"{robot.name}: held-out flights, {k}-step open-loop prediction vs real\n"
        "(in brackets: MSE / variance of the real values; y range: the real values')"
    )
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def _panel(axis, name: str, truth: np.ndarray, predicted: dict[str, np.ndarray]) -> None:
    """One variable: the real values and each prediction (labelled with its MSE over the real values'
    variance), framed on the real values so that a far-off prediction does not flatten them;
    the points left out of frame are counted, and a prediction that is constant says why."""
    x = np.arange(truth.size)
    axis.plot(x, truth, "k.", markersize=2, label="real")
    low, high = np.min(truth), np.max(truth)
    margin = 0.15 * max(high - low, 1e-9)
    spread = max(float(np.var(truth)), 1e-300)
    notes = []
    for label, values in predicted.items():
        nmse = float(np.mean((values - truth) ** 2)) / spread
        axis.plot(x, values, ".", markersize=2, label=f"{label} [{nmse:.3g}]")
        outside = int(np.sum((values < low - margin) | (values > high + margin)))
        if outside:
            notes.append(f"{label}: {outside} point(s) off frame")
        if np.ptp(values) <= 1e-6 * max(high - low, 1e-9):
            notes.append(f"{label}: constant (nothing in the MJCF moves it: no drag)")
    axis.set_ylim(low - margin, high + margin)
    axis.legend(loc="upper left", fontsize=6, markerscale=4, ncol=3)
    axis.set_ylabel(f"{name} ({VARIABLES[name][2]})")
    if notes:
        axis.text(0.99, 0.95, "; ".join(notes), transform=axis.transAxes, ha="right", va="top", fontsize=7)
