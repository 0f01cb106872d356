"""`mjlearn evaluate`: one-step, k-step and calibration errors of a trained model on test data, with plots."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlearn.cli.args import check_outputs, check_seed
from mjlearn.core.fileio import make_dir, remove_outputs, write_json
from mjlearn.data import Dataset

OUTPUTS = ("kstep.json", "trajectories.png", "kstep.png")

HELP = "evaluate a trained model on a dataset: DIR2/kstep.json, trajectories.png and kstep.png"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model", required=True, type=Path, help="directory from mjlearn train (or a model.pt)"
    )
    parser.add_argument("--data", required=True, help="test dataset .npz")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument(
        "--horizon",
        type=int,
        default=None,
        help="open-loop prediction steps k (default: the longest up to 50 that leaves 20 start points in the data)",
    )
    parser.add_argument(
        "--starts", type=int, default=200, help="start points for the k-step error, >= 2 (default 200)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed choosing the start points (default 0)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (default cpu)")


def main(args: argparse.Namespace) -> int:
    from mjlearn import evaluation
    from mjlearn.evaluation import format_one_step
    from mjlearn.evaluation.model_metrics import default_horizon
    from mjlearn.models import load_model

    check_seed(args.seed)
    check_outputs(args.out, *map(Path, OUTPUTS))
    data = Dataset.load(args.data)
    path = args.model / "model.pt" if args.model.is_dir() else args.model
    model = load_model(path, robot=data.meta.robot_identity, variables=data.variables, device=args.device)
    horizon = args.horizon
    if horizon is None:
        horizon, why = default_horizon(model, data)
        print(f"note: {why}")
    result = evaluation.evaluate(model, data, horizon, args.starts, args.seed)
    make_dir(args.out)
    remove_outputs(args.out, OUTPUTS)
    write_json(args.out / "kstep.json", {"model_file": str(path), "data": str(args.data), **result})
    title = f"{model.name} on {data.robot}"
    evaluation.plot_trajectories(
        {model.name: model},
        data,
        args.out / "trajectories.png",
        result["kstep"]["horizon"],
        title=f"{title}: open-loop prediction from the true actions",
    )
    evaluation.plot_kstep(
        {model.name: result["kstep"]}, args.out / "kstep.png", title=f"{title}: k-step error"
    )
    print(format_one_step(result["one_step"], f"{title}, {data.n_episodes} episodes"))
    groups = result["kstep"]["groups"]
    k = result["kstep"]["horizon"]
    starts = result["kstep"]["n_starts"]  # few on short real episodes: say how few the error rests on
    print(
        f"k-step normalised MSE at k = {k} ({starts} start points): "
        + ", ".join(f"{g} {v[-1]:.3g}" for g, v in groups.items())
    )
    if "calibration" in result and result["calibration"]["mean_z2"] is not None:
        c = result["calibration"]
        print(
            f"calibration: {c['within_1sigma']:.3f} within 1 sigma (0.683), {c['within_2sigma']:.3f} within 2 "
            f"(0.954), mean z^2 {c['mean_z2']:.3g} (1)"
        )
    print(f"wrote {args.out / 'kstep.json'}, trajectories.png and kstep.png")
    return 0
