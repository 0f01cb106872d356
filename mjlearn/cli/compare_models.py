"""`mjlearn compare-models`: dynamics models side by side on one dataset's held-out flights."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import add_thread_flags, distinct, names, parse_options, resolve_threads
from mjlearn.errors import EXIT_FAILED, ConfigError

HELP = "compare dynamics models on a dataset's held-out flights; writes table.md, results.json, kstep.png"
DEFAULT_MODELS = "lstsq,mlp,ensemble,gp,physics,residual"
REPORT_K = (1, 3, 10, 25)  # the k-step errors the table reports (those up to --horizon)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="dataset .npz (an imported log, say); split by flight")
    parser.add_argument(
        "--models",
        type=names,
        default=names(DEFAULT_MODELS),
        help=f"comma-separated NAME or NAME@LABEL (default: {DEFAULT_MODELS})",
    )
    parser.add_argument(
        "--history", type=_ints, default=(0,), help="comma-separated history lengths K (default: 0)"
    )
    parser.add_argument(
        "--seeds",
        type=int,
        default=3,
        help="seeds per random model; a deterministic one (lstsq, physics) is fitted once (default: 3)",
    )
    parser.add_argument(
        "--split",
        default="0.65,0.1,0.25",
        help="train,validation,test fractions of flights (default: %(default)s)",
    )
    parser.add_argument("--split-seed", type=int, default=0, help="seed of the split by flight (default: 0)")
    parser.add_argument(
        "--test-data", help="held-out dataset .npz (then --data splits into train/validation)"
    )
    parser.add_argument(
        "--channels", type=names, default=(), help="data channels every model takes as inputs (e.g. dt,vbat)"
    )
    parser.add_argument(
        "--model-option",
        action="append",
        default=[],
        metavar="[TARGET:]KEY=VALUE",
        help="model config field, for every model that has it or for one model name or label (repeatable)",
    )
    parser.add_argument("--horizon", type=int, default=25, help="k-step errors up to this k (default: 25)")
    parser.add_argument(
        "--starts", type=int, default=1000, help="k-step start points, at most, >= 2 (default: 1000)"
    )
    add_thread_flags(parser, torch_default=1)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (default cpu)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def main(args: argparse.Namespace) -> int:
    import torch

    from mjlearn.data import Dataset
    from mjlearn.experiments.model_comparison import ModelComparisonConfig, compare_models, parse_specs

    resolve_threads(args, "compare-models")
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    options = []
    for pair in args.model_option:
        target, sep, rest = pair.partition(":")
        if not sep or "=" in target:
            target, rest = "", pair
        options += [(target, key, value) for key, value in parse_options([rest], "--model-option")]
    config = ModelComparisonConfig(
        models=parse_specs(args.models, options),
        histories=args.history,
        seeds=args.seeds,
        split=_fractions(args.split),
        split_seed=args.split_seed,
        channels=args.channels,
        horizon=args.horizon,
        starts=args.starts,
        report_k=tuple(k for k in REPORT_K if k <= args.horizon) or (args.horizon,),
        device=args.device,
    )
    data = Dataset.load(args.data)
    test = None if args.test_data is None else Dataset.load(args.test_data, robot=data.robot)
    record = compare_models(data, config, args.out, test)
    print((args.out / "table.md").read_text(), end="")
    plot = args.out / "kstep.png"
    print(
        f"wrote {args.out / 'table.md'}, {args.out / 'results.json'}"
        + (f" and {plot}" if plot.exists() else "")
    )
    return 0 if any("error" not in cell for cell in record["cells"]) else EXIT_FAILED  # no model fitted


def _ints(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    return distinct(values, text)


def _fractions(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--split expects three comma-separated fractions, got {text!r}") from None
    if len(values) != 3:
        raise ConfigError(f"--split expects three fractions (train,validation,test), got {text!r}")
    return values
