"""`mjlearn calibrate`: identify a robot from its flight log and write it as a twin MJCF."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import check_outputs, check_seed

OUTPUTS = ("calibration.json", "calibration.png")

HELP = (
    "identify a robot's thrust map, inertia, motor lag, latency, rate damping, gyro bias and sensor noise from a "
    "flight log: OUT/<robot>_twin.xml, calibration.json and calibration.png"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="dataset .npz (mjlearn import or mjlearn collect)")
    parser.add_argument(
        "--robot", default="crazyflie", help="starting robot name or MJCF path (default crazyflie)"
    )
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--k", type=int, default=10, help="control steps per shooting window (default 10)")
    parser.add_argument(
        "--stride", type=int, default=None, help="rows between window starts (default k: no overlap)"
    )
    parser.add_argument(
        "--max-latency", type=int, default=3, help="latencies 0..N control steps are profiled (default 3)"
    )
    parser.add_argument(
        "--max-nfev", type=int, default=40, help="least-squares evaluations per latency (default 40)"
    )
    parser.add_argument("--threads", type=int, default=1, help="MuJoCo rollout threads (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the split by flight (default 0)")


def main(args: argparse.Namespace) -> int:
    from mjlearn.calibration.identify import CalibrationConfig
    from mjlearn.calibration.run import calibrate
    from mjlearn.core.fileio import make_dir, remove_outputs
    from mjlearn.data import Dataset
    from mjlearn.robots import load_robot

    check_seed(args.seed)
    config = CalibrationConfig(
        k=args.k,
        stride=args.stride,
        max_latency=args.max_latency,
        max_nfev=args.max_nfev,
        threads=args.threads,
    )
    robot = load_robot(args.robot)
    twin = Path(f"{robot.name.removesuffix('_real')}_twin.xml")
    check_outputs(args.out, *map(Path, OUTPUTS), twin)
    data = Dataset.load(args.data)
    make_dir(args.out)
    remove_outputs(args.out, (*OUTPUTS, str(twin)))
    record = calibrate(robot, data, args.out, config, seed=args.seed)
    p = record["parameters"]
    print(
        f"{robot.name}: thrust scale {', '.join(f'{v:.4g}' for v in p['thrust_scale'])}; inertia scale "
        f"{', '.join(f'{v:.4g}' for v in p['inertia_scale'])}; motor tau {p['motor_tau'] * 1e3:.3g} ms; "
        f"latency {p['latency']} step(s) of the log; rate damping {p['rate_damping']:.3g} N m s/rad"
    )
    for label, errors in record["kstep_nmse_held_out"].items():
        print(
            f"held-out k-step NMSE, {label}: "
            + ", ".join(f"k={k} {e['mean']:.3g}" for k, e in errors.items())
        )
    print(f"wrote {args.out / twin}, {args.out / OUTPUTS[0]} and {OUTPUTS[1]}")
    return 0
