"""`mjlearn collect`: fly exploration episodes and write them as a dataset (.npz).

Flags left out take `CollectConfig`'s defaults, which reproduce Table I for the Ionocraft: 250
sequences of 100 control steps, sigma_u 25 uN (the robot's `exploration_sigma`). Ctrl-C writes the
episodes finished so far and exits 130; memory running out writes them too and exits 4. Either way
the dataset says so: its metadata's `interrupted` is true and `collect_report` gives the episodes
asked for and gathered.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_task_option_flag,
    check_outputs,
    check_seed,
    parse_options,
    resolve_threads,
)
from mjlearn.errors import EXIT_ENVIRONMENT, EXIT_FAILED, EXIT_INTERRUPTED, ConfigError

HELP = "fly exploration episodes (random, pid-noise or uniform) and write them as a dataset"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", help="robot name or MJCF path (default: ionocraft)")
    parser.add_argument("--controller", help="random, pid-noise, uniform or pid (default: random)")
    parser.add_argument("--episodes", type=int, help="sequences to fly (default: 250, Table I)")
    parser.add_argument("--steps", type=int, help="control steps per sequence (default: 100, Table I)")
    parser.add_argument(
        "--sigma", type=float, help="thrust noise std in N (default: the robot's; Ionocraft 25e-6)"
    )
    parser.add_argument(
        "--obs", help="observation set: full, imu or comma-separated variables (default: full)"
    )
    parser.add_argument(
        "--noise",
        help="sensor noise std: one number, or one per variable comma-separated (default: the robot's)",
    )
    parser.add_argument(
        "--rate",
        type=float,
        dest="rate_hz",
        metavar="HZ",
        help="sensor rate in Hz (default: the robot's imu_rate for IMU variables, else every control step)",
    )
    parser.add_argument("--seed", type=int, help="base seed (default: 0)")
    parser.add_argument(
        "--task",
        help="hover, fly-out, track or disturb: initial states, termination, a reference or disturbances "
        "(default: hover)",
    )
    add_task_option_flag(parser)
    parser.add_argument("--fast", action="store_true", help="batch open-loop episodes through mujoco.rollout")
    parser.add_argument(
        "--sim-threads", type=int, metavar="N", help="MuJoCo threads of the --fast path (default: all cores)"
    )
    parser.add_argument("--threads", type=int, default=None, help=argparse.SUPPRESS)  # deprecated
    parser.set_defaults(_threads_mean="sim")
    parser.add_argument(
        "--out", type=Path, default=Path("data.npz"), help="dataset file (default: %(default)s)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def parse_noise(text: str | None) -> float | tuple[float, ...] | None:
    """'0.01' -> 0.01; '0.01,0.02' -> (0.01, 0.02)."""
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--noise expects a number or comma-separated numbers, got {text!r}") from None
    return values[0] if len(values) == 1 else values


def config_from_args(args: argparse.Namespace):
    """The CollectConfig the flags describe (flags left out take its defaults)."""
    from mjlearn.experiments.collect import CollectConfig, check_collection

    resolve_threads(args, "collect")
    if args.seed is not None:
        check_seed(args.seed)
    check_outputs(None, args.out)
    given = {
        "robot": args.robot,
        "controller": args.controller,
        "episodes": args.episodes,
        "steps": args.steps,
        "sigma": args.sigma,
        "obs": args.obs,
        "noise": parse_noise(args.noise),
        "rate_hz": args.rate_hz,
        "seed": args.seed,
        "task": args.task,
        "sim_threads": args.sim_threads,
        "task_options": parse_options(args.task_option, "--task-option") or None,
    }
    config = CollectConfig(fast=args.fast, **{k: v for k, v in given.items() if v is not None})
    check_collection(config, args.out)  # the dataset file fits on its disk
    return config


def resolved_config(args: argparse.Namespace) -> dict:
    """What the dataset's metadata will record as its collect_config (--print-config), and the file."""
    return {**dataclasses.asdict(config_from_args(args)), "out": str(args.out)}


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.collect import STOPPED_BY_MEMORY, collect

    config = config_from_args(args)
    dataset, summary = collect(config, progress=not args.no_progress)
    for line in summary.lines():
        print(line)
    kept = f"no episode finished; {args.out} not written"
    if dataset.n_episodes:
        dataset.save(args.out)  # a collection cut short is marked so (metadata interrupted: true)
        partial = f" ({summary.episodes} of {summary.requested} episodes, marked interrupted)"
        print(f"wrote {args.out}" + (partial if summary.stopped_by else ""))
        kept = f"{args.out} holds the {summary.episodes} finished"
    if summary.stopped_by == STOPPED_BY_MEMORY:
        print(
            f"mjlearn collect: error: out of memory after {summary.episodes} of {summary.requested} "
            f"episodes: {kept}",
            file=sys.stderr,
        )
        return EXIT_ENVIRONMENT
    if not dataset.n_episodes:
        print(f"mjlearn collect: {kept}", file=sys.stderr)
        return EXIT_INTERRUPTED if summary.interrupted else EXIT_FAILED
    return EXIT_INTERRUPTED if summary.interrupted else 0
