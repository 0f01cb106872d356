"""Controllers designed on the nominal robot, flown on a calibrated twin (issue 40's transfer table).

Each controller is built as `mjlearn run` builds it for the nominal robot (its PID gains, the LQR on
the nominal MJCF's linearisation, the MPC on a model fitted to the nominal's exploration flights) and
then flies, unchanged, the nominal robot and the twin from the same held-out starts of each seed.
A flight that ends early (tilt, flight box) or strays beyond the hover bound is a failure.

    python scripts/twin_transfer.py --twin runs/twin/crazyflie_twin.xml --seeds 1000-1009 --out transfer.json

Rates are successes / flights with a Wilson 95 % interval.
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


def transfer(twin: str, seeds: list[int], seconds: float | None, out: Path, only=None) -> list[dict]:
    """Every controller (of `only`, if given) x seed on the nominal robot and on the twin; rows
    written as they finish."""
    rows = []
    for name, model in CONTROLLERS:
        if only and name not in only:
            continue
        for seed in seeds:
            config = RunConfig(robot="crazyflie", controller=name, model=model, seed=seed)
            config = dataclasses.replace(config, eval_episodes=1, video=False, seconds=seconds)
            run = prepare_run(config, out.parent / f"{out.stem}-{name}-{seed}")
            controller = make_flight_controller(run.config, run.robot, run.model, run.device, run.data)
            for label, path in (("nominal", "crazyflie"), ("twin", twin)):
                started = time.perf_counter()
                metrics = fly_on(run.config, path, controller, run.seeds.evaluation[0])
                rows.append(_row(name, model, seed, label, metrics, time.perf_counter() - started))
                print(json.dumps(rows[-1]), flush=True)
            out.write_text(json.dumps({"twin": twin, "rows": rows}, indent=1))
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--twin", required=True, help="the twin MJCF (mjlearn calibrate)")
    parser.add_argument("--seeds", default="1000-1009", help="first-last seeds (default 1000-1009)")
    parser.add_argument("--seconds", type=float, default=None, help="flight length (default: the robot's)")
    parser.add_argument("--out", type=Path, required=True, help="results .json (run folders beside it)")
    parser.add_argument(
        "--controllers", default="pid,lqr,mpc,distill", help="which of pid, lqr, mpc, distill (default all)"
    )
    args = parser.parse_args()
    first, _, last = args.seeds.partition("-")
    seeds = list(range(int(first), int(last or first) + 1))
    load_robot(args.twin)  # refuses a file that is not a robot before any flight
    only = [c.strip() for c in args.controllers.split(",")]
    print(table(transfer(args.twin, seeds, args.seconds, args.out, only)))


if __name__ == "__main__":
    main()
