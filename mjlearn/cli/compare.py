"""`mjlearn compare`: models and planners side by side on robots over seeds (the oracle included)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_grid_flags,
    add_mpc_correction_flags,
    add_option_flags,
    add_thread_flags,
    check_outputs,
    defaults,
    grid_options,
    names,
    parse_options,
    resolve_threads,
)
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.protocol import DEFAULT_SEEDS, parse_seeds

HELP = (
    "compare models x planners on robots over seeds (a preset of study); writes table.md, results.json, "
    "compare.png, curves.png and index.html"
)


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
    add_mpc_correction_flags(parser)
    parser.add_argument(
        "--controllers",
        type=names,
        default=d.controllers,
        help="comma-separated flight controllers: mpc, distill, bptt, lqr, pid (default: mpc; the oracle "
        "flies mpc for a policy; lqr needs lstsq or the oracle, pid the oracle)",
    )
    parser.add_argument(
        "--seeds",
        default=DEFAULT_SEEDS,
        help="seeds per combination: report (1000-1019), tuning (0-9), a count N (0..N-1) or a list "
        "like 0,3,5-9 (default: %(default)s; docs/protocol.md)",
    )
    parser.add_argument("--task", default=d.task)
    parser.add_argument(
        "--seconds", type=float, default=None, help="flight length (default: each robot's episode)"
    )
    parser.add_argument("--explore-episodes", type=int, default=None)
    parser.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="model-based RL rounds (default: each robot's, as for run)",
    )
    add_option_flags(parser, policy=True)
    add_thread_flags(parser, torch_default=1, sim_help="MuJoCo threads per cell for the oracle (default: 1)")
    add_grid_flags(parser)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (models and MPC)")
    parser.add_argument("--out", type=Path, default=Path("runs/compare"))


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.compare import OUTPUTS, compare

    seeds = parse_seeds(args.seeds)
    resolve_threads(args, "compare")
    base = RunConfig(
        video=False,
        seconds=args.seconds,
        explore_episodes=args.explore_episodes,
        iterations=args.iterations,
        offset_free=args.offset_free,
        offset_window=args.offset_window,
        terminal_cost=args.terminal_cost,
        lqr_guide=args.lqr_guide,
        device=args.device,
        torch_threads=args.torch_threads,
        sim_threads=args.sim_threads,
        planner_options=parse_options(args.planner_option, "--planner-option"),
    )
    config = CompareConfig(
        robots=args.robots,
        models=args.models,
        planners=args.planners,
        controllers=args.controllers,
        policy_options=parse_options(args.policy_option, "--policy-option"),
        seeds=len(seeds),
        task=args.task,
        base=base,
        model_options=parse_options(args.model_option, "--model-option"),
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
