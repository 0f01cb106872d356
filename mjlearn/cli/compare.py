"""`mjlearn compare`: models and planners side by side on robots over seeds (the oracle included)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_controller_flags,
    add_option_flags,
    add_thread_flags,
    defaults,
    names,
    parse_options,
    resolve_threads,
)
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import BACKENDS, GridOptions

HELP = "compare models x planners on robots over seeds; writes table.md, results.json and compare.png"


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
    add_controller_flags(parser, defaults(RunConfig))
    parser.add_argument(
        "--seeds", type=int, default=d.seeds, help="seeds per combination (default: %(default)s)"
    )
    parser.add_argument("--task", default=d.task)
    parser.add_argument(
        "--seconds", type=float, default=None, help="flight length (default: each robot's episode)"
    )
    parser.add_argument("--explore-episodes", type=int, default=None)
    parser.add_argument("--iterations", type=int, default=0)
    add_option_flags(parser)
    add_thread_flags(parser, torch_default=1, sim_help="MuJoCo threads per cell for the oracle (default: 1)")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: all cores)"
    )
    parser.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    parser.add_argument("--resume", action="store_true", help="skip cells already complete in --out")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (models and MPC)")
    parser.add_argument("--gpus-per-cell", type=float, default=0.0, help="Ray GPU resources per cell")
    parser.add_argument("--out", type=Path, default=Path("runs/compare"))


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.compare import cells, compare

    resolve_threads(args, "compare")
    base = RunConfig(
        video=False,
        seconds=args.seconds,
        explore_episodes=args.explore_episodes,
        iterations=args.iterations,
        controller=args.controller,
        offset_free=not args.no_offset_free,
        offset_window=args.offset_window,
        terminal_cost=not args.no_terminal_cost,
        device=args.device,
        torch_threads=args.torch_threads,
        sim_threads=args.sim_threads,
        model_options=parse_options(args.model_option, "--model-option"),
        planner_options=parse_options(args.planner_option, "--planner-option"),
    )
    config = CompareConfig(
        robots=args.robots,
        models=args.models,
        planners=args.planners,
        seeds=args.seeds,
        task=args.task,
        base=base,
    )
    for cell in cells(config):  # fail fast on bad names or values, before any cell runs
        cell.config.resolve()
    options = GridOptions(
        backend=args.backend,
        workers=args.workers,
        resume=args.resume,
        address=args.address,
        gpus_per_cell=args.gpus_per_cell,
        threads_per_cell=args.torch_threads,
        progress=sys.stderr.isatty(),
    )
    compare(config, args.out, options)
    print((args.out / "table.md").read_text(), end="")
    print(f"wrote {args.out / 'table.md'}, {args.out / 'results.json'}, {args.out / 'compare.png'}")
    return 0
