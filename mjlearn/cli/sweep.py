"""`mjlearn sweep`: Fig. 6's hyperparameter sweep of the MLP; writes DIR/sweep.json and DIR/sweep.png."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import check_outputs, check_seed

HELP = "sweep the MLP's layers, width, learning rate and epochs (Fig. 6); write sweep.json and sweep.png"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mjlearn.experiments.sweep import SweepConfig

    parser.add_argument("--quick", action="store_true", help="a tiny sweep that runs in seconds")
    parser.add_argument("--out", type=Path, default=Path("sweep"), help="output directory (default: ./sweep)")
    parser.add_argument("--robot", default=SweepConfig.robot, help="robot (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of data, split and models (default: 0)")


def main(args: argparse.Namespace) -> int:
    import dataclasses

    from mjlearn.core.fileio import write_json
    from mjlearn.evaluation.experiment_plots import plot_sweep
    from mjlearn.experiments.sweep import QUICK, SweepConfig, sweep
    from mjlearn.robots import load_robot

    check_seed(args.seed)
    check_outputs(args.out, Path("sweep.json"), Path("sweep.png"))
    load_robot(args.robot)  # a bad name fails before any flight
    config = dataclasses.replace(QUICK if args.quick else SweepConfig(), robot=args.robot, seed=args.seed)
    result = sweep(config, progress=True)
    write_json(args.out / "sweep.json", result)
    plot_sweep(result, args.out / "sweep.png")
    for panel, rows in result["panels"].items():
        cells = ", ".join(
            f"{r['value']:g}{' ' + r['curve'] if r['curve'] else ''}: val {r['val_loss']:.3g} test {r['test_loss']:.3g}"
            for r in rows
        )
        print(f"{panel} {cells}")
    print(f"wrote {args.out / 'sweep.json'} and {args.out / 'sweep.png'}")
    return 0
