"""`mjlearn study`: a grid over any fields of the run config, over seeds, summarised as curves."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path

from mjlearn.cli import run as run_cli
from mjlearn.cli.args import (
    add_grid_flags,
    add_setting_flags,
    check_outputs,
    grid_options,
    parse_options,
    resolve_threads,
)
from mjlearn.errors import EXIT_ENVIRONMENT
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.protocol import DEFAULT_SEEDS, parse_seeds

HELP = (
    "vary any run settings (--vary FIELD=V1,V2,...) over seeds; writes results.json, table.md, "
    "curves.png, heatmap.png and index.html"
)
# The run settings whose help says what they mean for a grid's cells (study's and compare's)
CELL_HELPS = {
    "sim_threads": "MuJoCo threads of each cell's oracle rollouts (default: 1 per cell)",
    "video": "film every cell's flight: flight.mp4 (default: off)",
}


class _Default:
    """A run flag's default, marked so that a flag the user gave can be told from one left alone."""

    def __init__(self, value):
        self.value = value

    def __str__(self) -> str:  # what --help's %(default)s shows
        return str(self.value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="FIELD=V1,V2,...",
        help="an axis: a run setting (robot, model, obs, noise, explore_episodes, ...), model.KEY or "
        "planner.KEY, and its values (';' between values that hold commas); repeatable",
    )
    parser.add_argument(
        "--seeds",
        default=DEFAULT_SEEDS,
        help="seeds per combination: report (1000-1019), tuning (0-9), a count N (from --seed, default 0) "
        "or a list like 0,3,5-9 (default: %(default)s; docs/protocol.md)",
    )
    first = len(parser._actions)
    run_cli.add_config_arguments(parser, helps=CELL_HELPS)  # every `mjlearn run` flag: each cell's base
    for action in parser._actions[first:]:
        if not isinstance(action, argparse._AppendAction):
            action.default = _Default(action.default)
    parser.set_defaults(_run_flags=[a.dest for a in parser._actions[first:]])
    add_setting_flags(parser, RunConfig, only=("video",), helps=CELL_HELPS, defaults={"video": False})
    add_grid_flags(parser)
    parser.add_argument(
        "--dry-run", action="store_true", help="list the cells and estimate the wall time; run none"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/study"), help="output folder")


def _given_flags(args: argparse.Namespace) -> set[str]:
    """Replace the marked defaults by their values; return the run flags the user gave."""
    given = set()
    for dest in args._run_flags:
        value = getattr(args, dest)
        if isinstance(value, _Default):
            setattr(args, dest, value.value)
        elif dest in ("model_option", "planner_option"):
            prefix = "model." if dest == "model_option" else "planner."
            given |= {prefix + pair.partition("=")[0].replace("-", "_") for pair in value}
        else:
            given.add(dest)
    return given


def study_from_args(args: argparse.Namespace):
    """The StudyConfig the flags describe; raises ConfigError / UnknownNameError on bad input."""
    from mjlearn.experiments.config import options_for_model
    from mjlearn.experiments.study import StudyConfig, parse_axis

    given = _given_flags(args)
    seeds = parse_seeds(str(args.seeds), args.seed if "seed" in given else None)
    resolve_threads(args, "study")
    args.threads = None
    axes = tuple(parse_axis(text) for text in args.vary)
    # fixed model and policy options go to each model and policy of the study that has them
    options = parse_options(args.model_option, "--model-option")
    policy_options = parse_options(args.policy_option, "--policy-option")
    args.model_option, args.policy_option = [], []
    for axis in axes:  # the base takes each axis's first value, so that it is a config that can run
        if "." not in axis.field and axis.field != "video" and hasattr(args, axis.field):
            setattr(args, axis.field, axis.values[0])
    base = run_cli.config_from_args(args)
    base = dataclasses.replace(
        base, model_options=tuple(options_for_model(base.model, dict(options)).items())
    )
    return StudyConfig(
        axes=axes,
        seeds=seeds,
        base=base,
        fixed=tuple(sorted(given)),
        model_options=options,
        policy_options=policy_options,
    )


def _say(line: str) -> None:
    print(line, file=sys.stderr)


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.study import cells, run_study
    from mjlearn.experiments.study_estimate import estimate
    from mjlearn.experiments.study_outputs import OUTPUTS

    study = study_from_args(args)
    options = grid_options(args)
    grid = cells(study)  # every cell's config is checked here, before any runs
    if args.dry_run:
        for cell in grid:
            print(cell.name)
        print(estimate(grid, args.out, options).line())
        return 0
    check_outputs(args.out, *(Path(name) for name in OUTPUTS))
    started = time.perf_counter()
    command = shlex.join(["mjlearn", *args._argv])
    rows = run_study(study, args.out, options, command=command, log=_say, grid=grid)
    wall = time.perf_counter() - started
    results = json.loads((args.out / "results.json").read_text())
    print((args.out / "table.md").read_text(), end="")
    ran = len(grid) - (results["resume"] or {}).get("reused", 0)
    _say(
        f"study: {len(grid)} cells in {len(rows)} combinations ({ran} run), {wall / 60:.1f} min "
        f"({60 * ran / wall:.1f} cells/min); wrote {args.out / 'index.html'}"
    )
    failed = results["failed_outputs"]
    if failed:  # the results are in results.json; say what is missing, in one line
        missing = "; ".join(f"{name}: {reason}" for name, reason in failed.items())
        print(f"mjlearn study: error: not written (recorded in results.json): {missing}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    return 0


def resolved_config(args: argparse.Namespace) -> dict:
    """What the study will run (--print-config): its axes, seeds and base config."""
    from mjlearn.experiments.study_outputs import study_json

    return study_json(study_from_args(args), None)
