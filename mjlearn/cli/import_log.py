"""`mjlearn import`: turn a real flight log into an mjlearn dataset (.npz)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import names
from mjlearn.errors import ConfigError

HELP = "import a real flight log (format lambert-sas) as a dataset; print what was found"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="the log (.csv)")
    parser.add_argument("--format", required=True, help="log format: lambert-sas")
    parser.add_argument("--robot", default="crazyflie", help="robot the log is of (default: crazyflie)")
    parser.add_argument("--out", required=True, type=Path, help="dataset file to write (.npz)")
    parser.add_argument(
        "--dt", type=float, metavar="SECONDS", help="control period (default: median of the log's timestamps)"
    )
    parser.add_argument(
        "--accel-units",
        help="the log's accelerometer unit: g or m/s2 (default: the format's for the robot: m/s2 for the Crazyflie, g for the Ionocraft)",
    )
    parser.add_argument(
        "--negate",
        type=names,
        metavar="VARS",
        help="comma-separated variables whose sign to flip (default: the format's for the robot: pitch for the Crazyflie, az for the Ionocraft; 'none' for none)",
    )
    parser.add_argument(
        "--action-range", metavar="LOW,HIGH", help="declared action range (default: the robot's PWM range)"
    )
    parser.add_argument(
        "--on-bad-row",
        default="skip",
        help="rows with an empty, NaN or non-numeric cell, or one not finite in mjlearn's units: skip "
        "(and count them) or error (default: skip)",
    )


def main(args: argparse.Namespace) -> int:
    from mjlearn.core.fileio import check_output_file
    from mjlearn.data.importers import import_log
    from mjlearn.data.log_import import ImportOptions

    negate = None if args.negate is None else tuple(n for n in args.negate if n != "none")
    options = ImportOptions(
        robot=args.robot,
        dt=args.dt,
        accel_units=args.accel_units,
        negate=negate,
        action_range=_range(args.action_range),
        bad_rows=args.on_bad_row,
    )
    check_output_file(args.out)  # before the log is read: a bad --out loses no parsing
    dataset, report = import_log(args.file, args.format, options)
    print(report.summary())
    for note in report.notes:
        print(f"note: {note}")
    dataset.save(args.out)
    print(f"wrote {args.out}")
    return 0


def _range(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--action-range expects LOW,HIGH (two numbers), got {text!r}") from None
    return low, high
