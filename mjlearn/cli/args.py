"""Argument helpers every verb shares: option lists, thread flags, name lists and seeds.

One convention across verbs: `--model-option KEY=VALUE` / `--planner-option KEY=VALUE` set model and
planner config fields; `--torch-threads` is torch's CPU threads and `--sim-threads` MuJoCo's threads
(the batched collection path, the oracle's rollouts), wherever each applies. `--threads` is kept for one
release, meaning what it meant in that verb, with a deprecation line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from mjlearn.errors import ConfigError
from mjlearn.errors import check_seed as _check_seed


def names(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of names."""
    items = tuple(n.strip() for n in text.split(",") if n.strip())
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of names, got {text!r}")
    return items


def check_seed(seed: int, flag: str = "--seed") -> int:
    """Raise ConfigError unless the seed is one numpy accepts after mjlearn's offsets."""
    return _check_seed(seed, flag)


def defaults(config_class) -> argparse.Namespace:
    """A config dataclass's field defaults, without constructing (and so validating) one."""
    return argparse.Namespace(**{f.name: f.default for f in dataclasses.fields(config_class)})


def parse_options(pairs: list[str], flag: str) -> tuple[tuple[str, object], ...]:
    """KEY=VALUE pairs with JSON values where they parse (numbers, booleans), strings otherwise."""
    options = []
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} expects KEY=VALUE, got {pair!r}")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        options.append((key.replace("-", "_"), parsed))
    return tuple(options)


def add_option_flags(parser: argparse.ArgumentParser, model: bool = True, planner: bool = True) -> None:
    """--model-option and --planner-option, repeatable."""
    if model:
        parser.add_argument(
            "--model-option",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="model config field (repeatable)",
        )
    if planner:
        parser.add_argument(
            "--planner-option",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="planner config field (repeatable)",
        )


def add_controller_flags(parser: argparse.ArgumentParser, defaults: argparse.Namespace) -> None:
    """--controller, --no-offset-free, --no-terminal-cost and --offset-window, as `run` and `compare` read
    them into RunConfig."""
    parser.add_argument(
        "--controller",
        default=defaults.controller,
        help="what flies: mpc (the planner on the model), lqr (on --model oracle: MuJoCo's "
        "linearisation; --model lstsq: the fit) or pid (--model oracle) (default: %(default)s)",
    )
    parser.add_argument(
        "--no-offset-free",
        action="store_true",
        help="plan on the model as fitted, without the estimate of its one-step bias",
    )
    parser.add_argument(
        "--no-terminal-cost",
        action="store_true",
        help="MPC on the hover objective without the LQR cost-to-go of its model's linearisation",
    )
    parser.add_argument(
        "--offset-window",
        type=int,
        default=None,
        metavar="STEPS",
        help="control steps the bias estimate averages over (default: the robot's)",
    )


def add_thread_flags(
    parser: argparse.ArgumentParser,
    torch_default: int | None = None,
    sim_help: str | None = None,
    deprecated_threads: str | None = None,
) -> None:
    """--torch-threads (when torch_default is given or None-able), --sim-threads (when sim_help), and the
    deprecated --threads meaning `deprecated_threads` ("torch" or "sim")."""
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=torch_default,
        metavar="N",
        help=f"torch CPU threads (default: {torch_default or 'torch default'})",
    )
    if sim_help:
        parser.add_argument("--sim-threads", type=int, default=None, metavar="N", help=sim_help)
    if deprecated_threads:
        parser.add_argument("--threads", type=int, default=None, help=argparse.SUPPRESS)
        parser.set_defaults(_threads_mean=deprecated_threads)


def resolve_threads(args: argparse.Namespace, verb: str) -> None:
    """Fold a deprecated --threads into --torch-threads / --sim-threads (saying so once); check counts."""
    threads = getattr(args, "threads", None)
    if threads is not None:
        meaning = args._threads_mean
        print(
            f"mjlearn {verb}: --threads is deprecated and will be removed; use --{meaning}-threads",
            file=sys.stderr,
        )
        setattr(args, f"{meaning}_threads", threads)
    for flag in ("torch_threads", "sim_threads"):
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            raise ConfigError(f"--{flag.replace('_', '-')} must be >= 1, got {value}")
