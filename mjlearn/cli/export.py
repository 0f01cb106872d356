"""`mjlearn export`: write a dataset in another tool's format (mbrl: mbrl-lib 0.2's replay buffer)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "write a dataset in another tool's format (--format mbrl: mbrl-lib's replay_buffer.npz)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mjlearn.data.export import FORMATS

    parser.add_argument("data", metavar="DATA.npz", help="dataset from mjlearn collect (or run's data.npz)")
    parser.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="mbrl: mbrl-lib 0.2's ReplayBuffer file (terminated, truncated, trajectory_indices); "
        "mbrl-0.1: mbrl-lib 0.1's (done)",
    )
    parser.add_argument(
        "--out", required=True, type=Path, help="output file (mbrl: DIR/replay_buffer.npz, loaded from DIR)"
    )
    parser.add_argument(
        "--robot", default=None, help="robot name or MJCF path for the rewards (default: the dataset's)"
    )


def main(args: argparse.Namespace) -> int:
    from mjlearn.cli.args import check_outputs
    from mjlearn.data import Dataset

    check_outputs(None, args.out)  # before the dataset is read: not a device, not the dataset itself
    from mjlearn.data.export import MBRL_FILE, export

    dataset = Dataset.load(args.data)
    path = export(dataset, args.format, args.out, robot=args.robot)
    print(f"wrote {path}: {dataset.n_transitions} transitions of {dataset.n_episodes} episodes")
    if path.name != MBRL_FILE:
        print(f"note: mbrl-lib's ReplayBuffer.load(DIR) reads DIR/{MBRL_FILE}: rename the file to load it")
    return 0
