"""Why `mjlearn calibrate` and `compare-models` report different k-step errors for one twin on the
same held-out flights: the twin's k-step NMSE through calibrate's shooting (mjlearn.calibration),
its window choice changed one step at a time towards compare-models' (docs/real-data.md).

    python scripts/twin_kstep_windows.py --data real.npz --calibration twin/calibration.json

Rows, each adding one change to the row before it:
1. calibrate's own: windows of k airborne rows, 5 or more rows into their episode (warm rows), every row;
2. only windows with 25 rows ahead in their episode (compare-models' --horizon 25 picks its starts so);
3. from the first row after the action delay on (compare-models starts anywhere in an episode);
4. the motors started where the row before left them settled (compare-models' physics model with
   history 1 sees one row back), not computed from the whole episode's commands.
Grounded rows stay out of every row: calibrate's shooting starts each window in free air.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mjlearn.calibration.identify import REPORT_K, CalibrationConfig, warm_rows
from mjlearn.calibration.run import split_flights
from mjlearn.calibration.shooting import Parameters, Shooter, Windows
from mjlearn.data import Dataset
from mjlearn.robots import load_robot

AHEAD = 25  # compare-models' default horizon: its starts have this many rows ahead


class RecentMotors(Shooter):
    """Motors at each row's start settled at the row before's command (what one row of history
    tells the physics model), in place of the filter run over the whole episode."""

    def activations(self, commands: np.ndarray, tau: float) -> np.ndarray:
        previous = np.roll(commands, 1, axis=0)
        previous[self.first] = commands[self.first]
        return previous


def starts(shooter: Shooter, k: int, warm: int, ahead: int) -> Windows:
    """Windows of k airborne rows, `warm` rows or more into their episode, with `ahead` rows left."""
    windows = shooter.windows(k, 1, warm=warm)
    room = np.array([np.sum(shooter.episode[s:] == shooter.episode[s]) for s in windows.start])
    return Windows(windows.start[room >= ahead], k)


def nmse(shooter: Shooter, p: Parameters, windows: Windows) -> float:
    """Mean over variables of the k-th row's MSE over the variance of the true k-row change."""
    predicted = shooter.predict(p, windows)[:, -1]
    true = shooter.truth(windows)[:, -1]
    error = shooter.difference(predicted, true)
    change = shooter.difference(true, shooter.obs[windows.start])
    variance = change.var(axis=0)
    keep = variance > 1e-24
    return float(np.mean((error[:, keep] ** 2).mean(axis=0) / variance[keep]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--calibration", required=True, help="its calibration.json")
    args = parser.parse_args()
    record = json.loads(Path(args.calibration).read_text())
    p = Parameters(**{k: tuple(v) if isinstance(v, list) else v for k, v in record["parameters"].items()})
    robot = load_robot(record["robot_file"])
    _, held_out = split_flights(Dataset.load(args.data))  # calibrate's default split (seed 0)
    warm = warm_rows(CalibrationConfig(**record["config"]), held_out.meta.control_dt)
    rows = (
        ("calibrate's windows", Shooter, warm, 0),
        (f"+ only starts with {AHEAD} rows ahead", Shooter, warm, AHEAD),
        ("+ from the first row after the action delay", Shooter, p.latency, AHEAD),
        ("+ motors from one row back", RecentMotors, p.latency, AHEAD),
    )
    print("| windows | " + " | ".join(f"k = {k}" for k in REPORT_K) + " | starts at k = 10 |")
    print("|---|" + "---|" * (len(REPORT_K) + 1))
    for label, kind, first, ahead in rows:
        shooter = kind(robot, held_out)
        cells = [nmse(shooter, p, starts(shooter, k, first, max(ahead, k))) for k in REPORT_K]
        count = len(starts(shooter, 10, first, max(ahead, 10)).start)
        print(f"| {label} | " + " | ".join(f"{c:.3g}" for c in cells) + f" | {count} |", flush=True)


if __name__ == "__main__":
    main()
