"""`mjlearn bench`: the speed benchmark, every figure beside its reference; a table and a JSON file."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import check_outputs, names
from mjlearn.errors import UnknownNameError

HELP = "measure speed (loop, fast path, render, models, MPC, grid) beside references; write JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="small sizes, a few minutes")
    parser.add_argument(
        "--out", type=Path, default=Path("bench.json"), help="JSON file (default: %(default)s)"
    )
    parser.add_argument(
        "--only", type=names, default=(), help="comma-separated JSON keys to measure (default: all)"
    )


def main(args: argparse.Namespace) -> int:
    from mjlearn.bench.runner import SECTIONS, run_sections, table
    from mjlearn.core.fileio import write_json

    for key in args.only:
        if key not in SECTIONS:
            raise UnknownNameError("benchmark section", key, SECTIONS)
    check_outputs(None, args.out)
    results, failed = run_sections(list(args.only or SECTIONS), args.quick)
    write_json(args.out, results)
    print(table(results))
    print(f"wrote {args.out}" + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0
