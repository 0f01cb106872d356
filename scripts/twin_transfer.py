"""Controllers designed on the nominal robot, flown on a calibrated twin (issue 40's transfer table).

Each controller is built as `mjlearn run` builds it for the nominal robot (its PID gains, the LQR on
the nominal MJCF's linearisation, the MPC on a model fitted to the nominal's exploration flights) and
then flies, unchanged, the nominal robot and the twin from the same held-out starts of each seed.
A flight that ends early (tilt, flight box) or strays beyond the hover bound is a failure.

    python scripts/twin_transfer.py --twin runs/twin/crazyflie_twin.xml --seeds 1000-1009 --out transfer.json

Rates are successes / flights with a Wilson 95 % interval. Two checks of whether a failure on the twin
is the twin's or the controllers': `--designed-on twin` builds each controller for the twin itself
(as `mjlearn run --robot twin.xml` does) and flies it on both robots; `--replay real.npz
--calibration calibration.json` replays each held-out real flight's logged commands (the real PID's)
open loop through calibrate's shooting, from its first airborne row after the warm rows to its end,
on the nominal MJCF and on the twin, and reports whether the predicted tilt stays within the
robot's tilt limit, as the real robot's did.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from mjlearn.evaluation.statistics import success_summary
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import flight_env, flight_episode, flight_result, make_flight_controller
from mjlearn.experiments.run import prepare_run
from mjlearn.robots import load_robot

CONTROLLERS = (
    ("pid", "oracle"),
    ("lqr", "oracle"),
    ("mpc", "lstsq"),
    ("distill", "lstsq"),
)  # (controller, model)


def fly_on(config: RunConfig, robot_path: str, controller, seeds) -> dict:
    """One flight of `controller` (built for the nominal robot) on the robot at `robot_path`, with the
    nominal run's resolved settings (not re-derived for the twin: its latency would give a model a
    history the controller was not built with)."""
    flown = dataclasses.replace(config, robot=robot_path)
    robot = flown.robot_spec()
    env = flight_env(flown, robot)
    flying = flight_episode(flown, robot, env, controller, seeds, False)
    record = flying.episode.run()
    return flight_result(flown, robot, flying, record, controller, [], 0.0).metrics


def transfer(
    twin: str, seeds: list[int], seconds: float | None, out: Path, only=None, designed_on: str = "nominal"
) -> list[dict]:
    """Every controller (of `only`, if given) x seed, built for the robot `designed_on` names, on the
    nominal robot and on the twin; rows written as they finish."""
    rows = []
    for name, model in CONTROLLERS:
        if only and name not in only:
            continue
        for seed in seeds:
            design = twin if designed_on == "twin" else "crazyflie"
            config = RunConfig(robot=design, controller=name, model=model, seed=seed)
            config = dataclasses.replace(config, eval_episodes=1, video=False, seconds=seconds)
            run = prepare_run(config, out.parent / f"{out.stem}-{name}-{seed}")
            controller = make_flight_controller(run.config, run.robot, run.model, run.device, run.data)
            for label, path in (("nominal", "crazyflie"), ("twin", twin)):
                started = time.perf_counter()
                metrics = fly_on(run.config, path, controller, run.seeds.evaluation[0])
                rows.append(_row(name, model, seed, label, metrics, time.perf_counter() - started))
                print(json.dumps(rows[-1]), flush=True)
            out.write_text(json.dumps({"twin": twin, "designed_on": designed_on, "rows": rows}, indent=1))
    return rows


def _row(name, model, seed, label, metrics, wall_s) -> dict:
    keys = ("success", "seconds_aloft", "end_reason", "pos_rms_m", "tilt_rms_rad")
    return {"controller": name, "model": model, "seed": seed, "robot": label, "wall_s": wall_s} | {
        k: metrics[k] for k in keys
    }


def table(rows: list[dict]) -> str:
    """Markdown: per controller and robot, success k/n (Wilson 95 %), median time aloft and position RMS."""
    lines = ["| controller | flown on | success | 95 % CI | median s aloft | median position RMS (cm) |"]
    lines.append("|---|---|---|---|---|---|")
    for name, model in CONTROLLERS:
        for label in ("nominal", "twin"):
            chosen = [r for r in rows if r["controller"] == name and r["robot"] == label]
            if not chosen:
                continue
            summary = success_summary([bool(r["success"]) for r in chosen])
            low, high = summary["success_ci95"]
            aloft = np.median([r["seconds_aloft"] for r in chosen])
            rms = np.median([r["pos_rms_m"] for r in chosen]) * 100
            title = name if model == "oracle" else f"{name} on {model}"
            lines.append(
                f"| {title} | {label} | {summary['success']}/{summary['n']} | {low:.2f}-{high:.2f} | "
                f"{aloft:.2f} | {rms:.1f} |"
            )
    return "\n".join(lines)


def replay(data_path: str, calibration: Path) -> list[dict]:
    """Each held-out flight's episodes with 10 or more airborne rows after calibrate's warm rows,
    replayed open loop on their logged commands (nominal MJCF and twin): the predicted and the real
    largest tilt, and the row (s) at which the prediction first passes the tilt limit."""
    from mjlearn.calibration.identify import CalibrationConfig, warm_rows
    from mjlearn.calibration.run import split_flights
    from mjlearn.calibration.shooting import Parameters, Shooter, Windows, nominal
    from mjlearn.data import Dataset
    from mjlearn.robots.state import euler_to_quat, quat_to_matrix

    record = json.loads(calibration.read_text())
    fitted = {k: tuple(v) if isinstance(v, list) else v for k, v in record["parameters"].items()}
    robot = load_robot(record["robot_file"])
    _, held_out = split_flights(Dataset.load(data_path))  # calibrate's default split (seed 0)
    warm = warm_rows(CalibrationConfig(**record["config"]), held_out.meta.control_dt)
    shooter = Shooter(robot, held_out)
    limit = robot.param("tilt_limit")
    angles = shooter.angle_columns()

    def tilt(euler: np.ndarray) -> np.ndarray:  # the body z axis' angle from the vertical
        return np.arccos(np.clip(quat_to_matrix(euler_to_quat(euler))[..., 2, 2], -1.0, 1.0))

    rows = []
    for label, p in (("nominal", nominal(robot, fitted["latency"])), ("twin", Parameters(**fitted))):
        for e in range(held_out.n_episodes):
            rows_e = np.flatnonzero((shooter.episode == e) & shooter.airborne & (shooter.position >= warm))
            if len(rows_e) < 10 or np.any(np.diff(rows_e) != 1):
                continue
            window = Windows(rows_e[:1], len(rows_e))
            predicted = tilt(shooter.predict(p, window)[0][:, angles])
            real = tilt(shooter.truth(window)[0][:, angles])
            over = np.flatnonzero(predicted > limit)
            rows.append(
                {
                    "robot": label,
                    "episode": e,
                    "rows": len(rows_e),
                    "real_max_tilt": float(real.max()),
                    "predicted_max_tilt": float(predicted.max()),
                    "tipped_at_s": None
                    if over.size == 0
                    else float((over[0] + 1) * held_out.meta.control_dt),
                }
            )
    return rows


def replay_table(rows: list[dict]) -> str:
    lines = [
        "| replayed on | episodes | stay within the tilt limit | 95 % CI | median max tilt, predicted / real (deg) |"
    ]
    lines.append("|---|---|---|---|---|")
    for label in ("nominal", "twin"):
        chosen = [r for r in rows if r["robot"] == label]
        summary = success_summary([r["tipped_at_s"] is None for r in chosen])
        low, high = summary["success_ci95"]
        predicted = np.degrees(np.median([r["predicted_max_tilt"] for r in chosen]))
        real = np.degrees(np.median([r["real_max_tilt"] for r in chosen]))
        lines.append(
            f"| {label} | {summary['n']} | {summary['success']}/{summary['n']} | {low:.2f}-{high:.2f} | "
            f"{predicted:.1f} / {real:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--twin", required=True, help="the twin MJCF (mjlearn calibrate)")
    parser.add_argument("--seeds", default="1000-1009", help="first-last seeds (default 1000-1009)")
    parser.add_argument("--seconds", type=float, default=None, help="flight length (default: the robot's)")
    parser.add_argument("--out", type=Path, required=True, help="results .json (run folders beside it)")
    parser.add_argument(
        "--controllers", default="pid,lqr,mpc,distill", help="which of pid, lqr, mpc, distill (default all)"
    )
    parser.add_argument(
        "--designed-on",
        choices=("nominal", "twin"),
        default="nominal",
        help="the robot each controller is built for",
    )
    parser.add_argument("--replay", metavar="DATA", help="replay this log's held-out flights instead (.npz)")
    parser.add_argument("--calibration", type=Path, help="with --replay: the twin's calibration.json")
    args = parser.parse_args()
    if args.replay:
        rows = replay(args.replay, args.calibration)
        args.out.write_text(json.dumps({"twin": args.twin, "replay": rows}, indent=1))
        print(replay_table(rows))
        return
    first, _, last = args.seeds.partition("-")
    seeds = list(range(int(first), int(last or first) + 1))
    load_robot(args.twin)  # refuses a file that is not a robot before any flight
    only = [c.strip() for c in args.controllers.split(",")]
    print(table(transfer(args.twin, seeds, args.seconds, args.out, only, args.designed_on)))


if __name__ == "__main__":
    main()
