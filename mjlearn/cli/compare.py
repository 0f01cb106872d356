"""`mjlearn compare`: models and planners side by side on robots over seeds (the oracle included)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from mjlearn.cli import study as study_cli
from mjlearn.cli.args import (
    add_grid_flags,
    add_setting_flags,
    check_outputs,
    defaults,
    grid_options,
    names,
    resolve_threads,
    settings_from_args,
)
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.protocol import DEFAULT_SEEDS, parse_seeds

HELP = (
    "compare models x planners on robots over seeds (a preset of study); writes table.md, results.json, "
    "compare.png, curves.png and index.html"
)


# The run settings compare exposes, each as `mjlearn run`'s flag, in these groups of --help
_CORRECTIONS = ("offset_free", "offset_window", "terminal_cost", "lqr_guide")
_FLIGHT = ("task", "seconds", "explore_episodes", "iterations", "sb3_policy")
_OPTIONS = ("model_options", "planner_options", "policy_options", "task_options")
_THREADS = ("torch_threads", "sim_threads")
_AFTER_GRID = ("video", "device")
# compare's own: the model and policy options go to CompareConfig, the rest to its base run (the task
# too, so that its task options are checked against it)
_NOT_BASE = ("model_options", "policy_options")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = defaults(CompareConfig)
    parser.add_argument(
        "--robots", type=names, default=d.robots, help="comma-separated (default: crazyflie,ionocraft)"
    )
    parser.add_argument(
        "--models", type=names, default=d.models, help="comma-separated (default: lstsq,mlp,ensemble)"
    )
    parser.add_argument(
        "--planners", type=names, default=d.planners, help="comma-separated (default: shooting,cem)"
    )
    add_setting_flags(parser, RunConfig, only=_CORRECTIONS)
    parser.add_argument(
        "--controllers",
        type=names,
        default=d.controllers,
        help="comma-separated flight controllers: mpc, distill, bptt, lqr, pid, position-pid (default: mpc; "
        "the oracle flies mpc for a policy; lqr needs lstsq or the oracle, pid and position-pid the oracle)",
    )
    parser.add_argument(
        "--seeds",
        default=DEFAULT_SEEDS,
        help="seeds per combination: report (1000-1019), tuning (0-9), a count N (0..N-1) or a list "
        "like 0,3,5-9 (default: %(default)s; docs/protocol.md)",
    )
    add_setting_flags(parser, RunConfig, only=_FLIGHT + _OPTIONS + _THREADS, helps=study_cli.CELL_HELPS)
    add_grid_flags(parser)
    add_setting_flags(
        parser, RunConfig, only=_AFTER_GRID, helps=study_cli.CELL_HELPS, defaults={"video": False}
    )
    parser.add_argument("--out", type=Path, default=Path("runs/compare"))


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.compare import OUTPUTS, compare

    seeds = parse_seeds(args.seeds)
    resolve_threads(args, "compare")
    settings = settings_from_args(
        RunConfig, args, only=_CORRECTIONS + _FLIGHT + _OPTIONS + _THREADS + _AFTER_GRID
    )
    base = RunConfig(**{k: v for k, v in settings.items() if k not in _NOT_BASE})
    config = CompareConfig(
        robots=args.robots,
        models=args.models,
        planners=args.planners,
        controllers=args.controllers,
        policy_options=settings["policy_options"],
        seeds=len(seeds),
        task=args.task,
        base=base,
        model_options=settings["model_options"],
    )
    options = grid_options(args)
    check_outputs(args.out, *(Path(name) for name in OUTPUTS))  # every cell is checked in compare()
    command = shlex.join(["mjlearn", *args._argv])
    compare(
        config, args.out, options, log=lambda line: print(line, file=sys.stderr), command=command, seeds=seeds
    )
    print((args.out / "table.md").read_text(), end="")
    print(
        f"wrote {args.out / 'table.md'}, {args.out / 'results.json'}, {args.out / 'compare.png'}, {args.out / 'index.html'}"
    )
    return 0
