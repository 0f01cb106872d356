"""`mjlearn export`: write a dataset in another tool's format (mbrl: mbrl-lib's replay buffer)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "write a dataset in another tool's format (--format mbrl: mbrl-lib's replay_buffer.npz)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mjlearn.data.export import FORMATS

    parser.add_argument("data", metavar="DATA.npz", help="dataset from mjlearn collect (or run's data.npz)")
    parser.add_argument("--format", required=True, choices=FORMATS, help="mbrl: mbrl-lib's ReplayBuffer file")
    parser.add_argument("--out", required=True, type=Path, help="output file (mbrl: replay_buffer.npz)")
    parser.add_argument(
        "--robot", default=None, help="robot name or MJCF path for the rewards (default: the dataset's)"
    )


def main(args: argparse.Namespace) -> int:
    from mjlearn.data import Dataset
    from mjlearn.data.export import export

    dataset = Dataset.load(args.data)
    path = export(dataset, args.format, args.out, robot=args.robot)
    print(f"wrote {path}: {dataset.n_transitions} transitions of {dataset.n_episodes} episodes")
    return 0
