"""What one rate damping per body axis would do for a calibrated twin (issue 40's accuracy targets).

Calibrate's twin damps its body rates through the free joint's damping, one number for all six dofs
(MJCF has no per-axis joint damping), and on the shared log it sits at a roll time constant of
36 ms against 402-438 ms in pitch and yaw (one damping, three inertias); its one-step gyro residuals
are mostly a linear function of the rates and commands they start from. This refits, on
calibrate's training windows and with its other parameters held, the three inertia scales and a
damping per body axis in the compiled model (dof_damping), and reports the held-out k-step NMSE
(calibrate's measure) before and after. A diagnostic: no twin file can carry the result yet. It
prints first what the one-step residuals follow (`residual_look`).

    python scripts/twin_axis_damping.py --data real.npz --calibration twin/calibration.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import least_squares

from mjlearn.calibration.identify import (
    REPORT_K,
    CalibrationConfig,
    change_scale,
    residuals,
    shooter_kstep,
    warm_rows,
)
from mjlearn.calibration.run import split_flights
from mjlearn.calibration.shooting import Parameters, Shooter, free_dofs
from mjlearn.data import Dataset
from mjlearn.robots import load_robot


class AxisDamping(Shooter):
    """calibrate's shooting with the free joint's three angular dofs damped each by its own number."""

    def __init__(self, robot, data, axis_damping=(0.0, 0.0, 0.0)):
        super().__init__(robot, data)
        self.axis_damping = np.asarray(axis_damping, dtype=float)  # N m s/rad about body x, y, z

    def apply(self, p: Parameters):
        model = super().apply(p)
        dofs = free_dofs(model, self._body)
        model.dof_damping[dofs.start + 3 : dofs.stop] = self.axis_damping
        mujoco.mj_setConst(model, mujoco.MjData(model))
        return model


def fit(shooter: AxisDamping, p: Parameters, windows, scale, nfev: int) -> tuple[Parameters, np.ndarray]:
    """Inertia scales (3) and log10 of the per-axis rates d / I_nominal (1/s), the rest held."""
    unit = shooter.nominal_inertia

    def unpack(x):
        shooter.axis_damping = unit * 10.0 ** x[3:]
        return dataclasses.replace(p, inertia_scale=tuple(x[:3]), rate_damping=0.0)

    start = np.concatenate([p.inertia_scale, np.log10(np.full(3, p.rate_damping) / unit)])
    low = np.array([0.2, 0.2, 0.2, -3.0, -3.0, -3.0])
    high = np.array([40.0, 40.0, 40.0, 3.0, 3.0, 3.0])
    result = least_squares(
        lambda x: residuals(shooter, unpack(x), windows, scale),
        np.clip(start, low, high),
        bounds=(low, high),
        x_scale="jac",
        diff_step=1e-4,
        max_nfev=nfev,
    )
    return unpack(result.x), shooter.axis_damping.copy()


def residual_look(robot, train: Dataset, p: Parameters, warm: int) -> None:
    """What the twin's one-step residuals on the training flights follow: the battery voltage (a
    thrust drop over the flight would show in az), and a linear function of each window's start
    rates and four commands (least squares; the share of each residual's variance it explains)."""
    shooter = Shooter(robot, train)
    windows = shooter.windows(1, 1, warm=warm)
    r = shooter.difference(shooter.predict(p, windows), shooter.truth(windows))[:, 0]
    channels = list(train.meta.channels)
    vbat = np.concatenate(
        [train.episode_channels(e)[: int(n), channels.index("vbat")] for e, n in enumerate(train.lengths)]
    )[windows.start]
    rates = shooter.obs[windows.start][:, [shooter.variables.index(g) for g in ("gx", "gy", "gz")]]
    commands = shooter.actions[windows.start] / 65535.0
    design = np.concatenate([np.ones((len(rates), 1)), rates, commands - commands.mean(0)], axis=1)
    print(f"one-step residuals on {len(windows.start)} training rows:")
    for name in ("gx", "gy", "gz", "az"):
        y = r[:, shooter.variables.index(name)]
        coef = np.linalg.lstsq(design, y, rcond=None)[0]
        share = 1.0 - np.var(y - design @ coef) / np.var(y)
        print(
            f"  {name}: corr with vbat {np.corrcoef(y, vbat)[0, 1]:+.3f}; rates and commands explain {share:.0%}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--calibration", required=True, type=Path, help="calibrate's calibration.json")
    parser.add_argument("--max-nfev", type=int, default=30)
    args = parser.parse_args()
    record = json.loads(args.calibration.read_text())
    p = Parameters(**{k: tuple(v) if isinstance(v, list) else v for k, v in record["parameters"].items()})
    config = CalibrationConfig(**record["config"])
    robot = load_robot(record["robot_file"])
    train, held_out = split_flights(Dataset.load(args.data))  # calibrate's default split (seed 0)
    warm = warm_rows(config, train.meta.control_dt)
    shooter = AxisDamping(robot, train)
    windows = shooter.windows(config.k, config.stride or config.k, warm=warm)
    residual_look(robot, train, p, warm)
    before = shooter_kstep(Shooter(robot, held_out), p, warm)
    q, damping = fit(shooter, p, windows, change_scale(shooter), args.max_nfev)
    after = shooter_kstep(AxisDamping(robot, held_out, damping), q, warm)
    taus = (shooter.nominal_inertia * np.asarray(q.inertia_scale)) / damping
    print(f"inertia scale {np.round(q.inertia_scale, 3).tolist()}, axis damping {damping.tolist()} N m s/rad")
    print(f"body-rate time constants {np.round(1e3 * taus, 1).tolist()} ms")
    print("| twin | " + " | ".join(f"k = {k}" for k in REPORT_K) + " |")
    print("|---|" + "---|" * len(REPORT_K))
    for label, table in (("calibrate's (one damping)", before), ("a damping per axis", after)):
        print(f"| {label} | " + " | ".join(f"{table[k]['mean']:.3g}" for k in REPORT_K if k in table) + " |")


if __name__ == "__main__":
    main()
