"""`mjlearn run`: the full stack in one command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjlearn.cli.args import add_deprecated_threads, add_setting_flags, resolve_threads, settings_from_args
from mjlearn.errors import EXIT_ENVIRONMENT, EXIT_FAILED
from mjlearn.experiments.config import PLANNER_FREE, POLICY_CONTROLLERS, RunConfig

HELP = "explore -> fit a model -> fly the true robot with MPC (or a policy) on it -> metrics, plots and video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    add_setting_flags(parser, RunConfig, only=("video",))
    parser.add_argument(
        "--tensorboard",
        type=Path,
        default=None,
        metavar="DIR",
        help="also log each fit's epochs for TensorBoard under DIR/round-K (the tensorboard extra)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: runs/ROBOT-MODEL-PLANNER-seedK)"
    )


def add_config_arguments(parser: argparse.ArgumentParser, helps: dict[str, str] | None = None) -> None:
    """The flags of every RunConfig field but the video switch (`mjlearn study` takes them as its base,
    with a video switch of its own default; `helps`: its own help texts), and the deprecated --threads
    (torch's)."""
    add_setting_flags(parser, RunConfig, exclude=("video",), helps=helps)
    add_deprecated_threads(parser, "torch")


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The RunConfig the flags describe (not yet resolved)."""
    resolve_threads(args, "run")
    return RunConfig(**settings_from_args(RunConfig, args))


def default_out(config: RunConfig) -> Path:
    """runs/ROBOT-MODEL-PLANNER-seedK, with the controller before the seed when it is not MPC."""
    parts = [Path(config.robot).stem, config.model]
    parts += [] if config.controller in PLANNER_FREE else [config.planner]
    parts += [] if config.controller == "mpc" else [config.controller]
    return Path("runs") / "-".join([*parts, f"seed{config.seed}"])


def resolved_config(args: argparse.Namespace) -> dict:
    """What config.json will hold (--print-config)."""
    return config_from_args(args).resolve().record()


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.run import describe_controller, run_experiment

    config = config_from_args(args).resolve()
    out = args.out or default_out(config)
    metrics = run_experiment(
        config,
        out,
        progress=sys.stderr.isatty(),
        log=lambda m: print(m, file=sys.stderr),
        tensorboard=args.tensorboard,
    )
    verdict = "SUCCESS" if metrics["success"] else "FAILED"
    trained = (
        f", trained in {metrics['policy_train_s']:.0f} s" if config.controller in POLICY_CONTROLLERS else ""
    )
    print(
        f"{verdict}: {metrics['robot']} {metrics['task']} with {describe_controller(config)}: "
        f"{_held(metrics)}; first flight "
        f"{metrics['seconds_aloft']:.2f} s aloft ({metrics['end_reason']}), position RMS "
        f"{metrics['pos_rms_m'] * 100:.2f} cm, tilt RMS {metrics['tilt_rms_rad']:.3f} rad, yaw drift "
        f"{metrics['yaw_drift_rad']:.3f} rad, {_decision(metrics['decision_ms_median'])}/decision "
        f"({_realtime(metrics['realtime_factor'])}){trained}, "
        f"data {metrics['data_seconds']:.2f} s, wall {metrics['wall_s']:.0f} s -> {out}"
        + slower_than_real_time(metrics, config.robot_spec().control_dt)
    )
    failed = metrics["failed_outputs"]
    if failed:  # the results are in metrics.json; say what is missing, in one line
        missing = "; ".join(f"{name}: {reason}" for name, reason in failed.items())
        print(f"mjlearn run: error: not written (recorded in metrics.json): {missing}", file=sys.stderr)
    if not metrics["success"]:
        return EXIT_FAILED
    return EXIT_ENVIRONMENT if failed else 0


def slower_than_real_time(metrics: dict, control_dt: float) -> str:
    """The summary line's warning when the flight's controller decided slower than the robot's control
    period (metrics' realtime_factor = control period / median decision time below 1); empty otherwise."""
    factor = metrics["realtime_factor"]
    if factor is None or factor >= 1.0:
        return ""
    who = "MPC" if "mpc_ms_median" in metrics else "controller"
    return (
        f" (WARNING: {who} slower than real time: {metrics['decision_ms_median']:.2f} ms per decision "
        f"against a {1e3 * control_dt:g} ms control period, realtime_factor {factor:.2f}; a robot would "
        "not wait)"
    )


def _held(metrics: dict) -> str:
    """The evaluation's verdict in words: "3 of 3 held-out flights succeeded (position RMS median
    0.31 cm, worst 0.40 cm)"."""
    text = f"{metrics['eval_successes']} of {metrics['eval_episodes']} held-out flights succeeded"
    if metrics["pos_rms_median_m"] is None:
        return text
    return (
        f"{text} (position RMS median {metrics['pos_rms_median_m'] * 100:.2f} cm, worst "
        f"{metrics['pos_rms_worst_m'] * 100:.2f} cm)"
    )


def _realtime(factor: float | None) -> str:
    return "real-time factor -" if factor is None else f"real-time factor {factor:.2f}"


def _decision(ms: float) -> str:
    return f"{ms:.1f} ms" if ms >= 0.1 else f"{ms * 1e3:.0f} us"
