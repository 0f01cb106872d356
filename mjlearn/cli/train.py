"""`mjlearn train`: fit a dynamics model to a dataset and report its held-out error."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_model_option_flag,
    add_thread_flags,
    check_outputs,
    check_seed,
    explicit_flags,
    names,
    parse_options,
    resolve_threads,
)
from mjlearn.core.fileio import make_dir, remove_output, write_json
from mjlearn.data import Dataset
from mjlearn.data.dataset import SPLIT_GAP
from mjlearn.models.train_log import TRAIN_LOG, require_tensorboard, tensorboard_logging

HELP = "fit a dynamics model (lstsq, mlp, ensemble, structured, gp, physics, residual) to a dataset; write DIR/model.pt"
SHORTCUTS = ("epochs", "hidden", "layers", "lr")  # --epochs N is --model-option epochs=N


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mjlearn.models import available_models

    parser.add_argument(
        "--data", required=True, help="dataset .npz (split by episode, or by flight, into train/val/test)"
    )
    parser.add_argument("--model", required=True, choices=available_models(), help="model to fit")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--val-data", help="separate validation dataset (then --data splits into train/test)")
    add_model_option_flag(parser)
    parser.add_argument(
        "--channels", type=names, default=(), help="data channels the model takes as inputs (e.g. dt,vbat)"
    )
    parser.add_argument("--epochs", type=int, help="shortcut for --model-option epochs=N (network models)")
    parser.add_argument("--hidden", type=int, help="shortcut for --model-option hidden=N (network models)")
    parser.add_argument("--layers", type=int, help="shortcut for --model-option layers=N (network models)")
    parser.add_argument("--lr", type=float, help="shortcut for --model-option lr=X (network models)")
    add_thread_flags(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed of the split and the model (default 0)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (default cpu)")
    parser.add_argument(
        "--progress", action="store_true", help="show the progress bar even when stderr is not a terminal"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (default: on a terminal)")
    parser.add_argument(
        "--tensorboard",
        type=Path,
        metavar="DIR",
        help="also log the epochs for TensorBoard in DIR (the tensorboard extra)",
    )


def model_options(args: argparse.Namespace) -> dict:
    """--model-option pairs with the shortcut flags (--epochs, ...) applied over them; a shortcut read
    from a --config file yields to a --model-option of the command line (the command line wins)."""
    explicit = explicit_flags(args)
    shortcuts = {k: getattr(args, k) for k in SHORTCUTS if getattr(args, k) is not None}
    options = {k: v for k, v in shortcuts.items() if k not in explicit}
    options.update(parse_options(args.model_option, "--model-option"))
    options.update({k: v for k, v in shortcuts.items() if k in explicit})
    return options


def _flight_ids(data: Dataset, **parts: Dataset) -> dict:
    """{"flight_ids": each part's flights, as the log numbers them} for data with flights (an imported
    log), so that its test flights can be rebuilt; {} for data whose episodes are its flights."""
    if not data.meta.flights:
        return {}
    return {"flight_ids": {name: sorted(set(part.flight_ids.tolist())) for name, part in parts.items()}}


def resolved_config(args: argparse.Namespace) -> dict:
    """The fit this command would run (--print-config): the model's full config, data, split seed."""
    from mjlearn.models import MODELS, config_from_dict

    resolve_threads(args, "train")
    check_seed(args.seed)
    config = config_from_dict(MODELS[args.model], model_options(args))
    return {
        "model": args.model,
        "config": dataclasses.asdict(config),
        "data": str(args.data),
        "val_data": None if args.val_data is None else str(args.val_data),
        "seed": args.seed,
        "device": args.device,
        "torch_threads": args.torch_threads,
        "out": str(args.out),
    }


def main(args: argparse.Namespace) -> int:
    import torch

    from mjlearn.evaluation import format_one_step, one_step
    from mjlearn.models import config_from_dict, make_model, model_class

    resolve_threads(args, "train")
    check_seed(args.seed)
    check_outputs(args.out, Path("model.pt"), Path("metrics.json"))
    options = model_options(args)
    config_from_dict(model_class(args.model), options)  # a bad option fails before the data load
    if args.tensorboard:
        require_tensorboard(args.tensorboard)
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    data = Dataset.load(args.data)
    train, validation, test = _parts(args, data)
    model = make_model(
        args.model,
        data.robot,
        data.variables,
        seed=args.seed,
        device=args.device,
        channels=args.channels,
        **options,
    )
    progress = not args.no_progress and (args.progress or sys.stderr.isatty())
    with tensorboard_logging(args.tensorboard):
        history = model.fit(train, validation, progress=progress)
    test_metrics = one_step(model, test)
    make_dir(args.out)
    remove_output(args.out / "metrics.json")  # written last: the folder is complete when it is back
    model.save(args.out / "model.pt")
    parts = {"train": train, "validation": validation, "test": test}
    write_json(args.out / "metrics.json", _metrics(args, model, data, parts, history, test_metrics))
    print(format_one_step(test_metrics, f"{model.name} on {test.n_episodes} held-out episodes"))
    written = [args.out / "model.pt", args.out / "metrics.json"]
    written += [args.out / TRAIN_LOG] if (args.out / TRAIN_LOG).is_file() else []
    print(f"wrote {', '.join(map(str, written))}")
    return 0


def _parts(args: argparse.Namespace, data: Dataset) -> tuple[Dataset, Dataset, Dataset]:
    """Train, validation and test data: --val-data for validation (checked to be the same robot's)
    and 90/10 of the data, or 80/10/10 of the data."""
    if args.val_data:
        validation = Dataset.load(args.val_data, robot=data.meta.robot_identity)
        train, test = _split(data, (0.9, 0.1), args.seed)
        return train, validation, test
    train, validation, test = _split(data, (0.8, 0.1, 0.1), args.seed)
    return train, validation, test


def _metrics(
    args: argparse.Namespace,
    model,
    data: Dataset,
    parts: dict[str, Dataset],
    history: dict,
    test_metrics: dict,
) -> dict:
    """metrics.json: the model, the data's parts, the fit's history and the one-step errors."""
    from mjlearn.evaluation import one_step

    return {
        "model": model.name,
        "config": dataclasses.asdict(model.config),
        "robot": model.robot,
        "variables": list(model.variables),
        "channels": list(model.channels),
        "action_unit": model.action_unit,
        "seed": args.seed,
        "data": str(args.data),
        "episodes": {name: part.n_episodes for name, part in parts.items()},
        "flights": {name: part.n_flights for name, part in parts.items()},
        **_flight_ids(data, **parts),
        "fit": history,
        "validation": one_step(model, parts["validation"]),
        "test": test_metrics,
    }


def _split(data: Dataset, fractions: tuple[float, ...], seed: int) -> tuple[Dataset, ...]:
    """By flights, or (fewer flights than parts) by contiguous time blocks, which it says on stdout."""
    if data.splits_in_time(len(fractions)):
        print(
            f"note: {data.n_flights} flight(s) for {len(fractions)} parts: split into contiguous time blocks "
            f"({'/'.join(f'{f:g}' for f in fractions)} of the steps, {SPLIT_GAP} steps dropped at each cut)"
        )
    return data.split(fractions, seed=seed)
