"""Fig. 6's hyperparameter sweep: `python scripts/sweep.py [--quick] [--out DIR] [--robot R] [--seed S]`.

Writes DIR/sweep.json and DIR/sweep.png. The logic lives in mjlearn.experiments.sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.experiments.sweep import QUICK, SweepConfig, plot_sweep, sweep
from mjlearn.fileio import write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny sweep that runs in seconds")
    parser.add_argument("--out", type=Path, default=Path("sweep"), help="output directory (default ./sweep)")
    parser.add_argument("--robot", default=SweepConfig.robot, help="robot (default ionocraft)")
    parser.add_argument("--seed", type=int, default=0, help="seed of data, split and models (default 0)")
    args = parser.parse_args()
    config = dataclasses.replace(QUICK if args.quick else SweepConfig(), robot=args.robot, seed=args.seed)
    result = sweep(config, progress=True)
    write_json(args.out / "sweep.json", result)
    plot_sweep(result, args.out / "sweep.png")
    for panel, rows in result["panels"].items():
        print(panel, ", ".join(f"{r['value']:g}{' ' + r['curve'] if r['curve'] else ''}: val {r['val_loss']:.3g} "
                               f"test {r['test_loss']:.3g}" for r in rows))
    print(f"wrote {args.out / 'sweep.json'} and {args.out / 'sweep.png'}")


if __name__ == "__main__":
    main()
