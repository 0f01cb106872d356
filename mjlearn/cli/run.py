"""`mjlearn run`: the full stack in one command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_controller_flags,
    add_option_flags,
    add_thread_flags,
    check_seed,
    defaults,
    parse_options,
    resolve_threads,
)
from mjlearn.experiments.config import RunConfig

HELP = "explore -> fit a model -> fly the true robot with MPC on it -> metrics, plots and video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = defaults(RunConfig)
    parser.add_argument("--robot", default=d.robot, help="robot name or MJCF path (default: %(default)s)")
    parser.add_argument("--task", default=d.task, help="hover or fly-out (default: %(default)s)")
    parser.add_argument(
        "--model",
        default=d.model,
        help="lstsq, mlp, ensemble, structured, gp or oracle (default: %(default)s)",
    )
    parser.add_argument(
        "--planner",
        default=d.planner,
        help="shooting, random, cem or mppi (default: the robot's: crazyflie cem, ionocraft random)",
    )
    add_controller_flags(parser, d)
    parser.add_argument("--objective", default=None, help="MPC cost (default: the task's)")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument(
        "--seconds", type=float, default=None, help="flight length (default: the robot's episode)"
    )
    parser.add_argument(
        "--iterations", type=int, default=d.iterations, help="model-based RL rounds after the first flight"
    )
    parser.add_argument(
        "--explore-controller", default=d.explore_controller, help="pid-noise, random or uniform"
    )
    parser.add_argument(
        "--explore-episodes", type=int, default=None, help="default: the robot's exploration budget"
    )
    parser.add_argument("--explore-steps", type=int, default=d.explore_steps)
    parser.add_argument(
        "--sigma", type=float, default=None, help="exploration noise (N); default: the robot's"
    )
    parser.add_argument(
        "--obs", default=d.obs, help="observation set the model learns on: full, imu or variables"
    )
    parser.add_argument("--device", default=d.device, help="cpu, cuda or auto")
    add_thread_flags(
        parser,
        torch_default=d.torch_threads,
        sim_help="MuJoCo threads of the oracle's rollouts (default: all cores)",
        deprecated_threads="torch",
    )
    parser.add_argument("--no-video", action="store_true", help="skip flight.mp4")
    parser.add_argument("--camera", default=d.camera)
    parser.add_argument("--fps", type=int, default=d.fps)
    parser.add_argument("--width", type=int, default=d.width)
    parser.add_argument("--height", type=int, default=d.height)
    add_option_flags(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: runs/ROBOT-MODEL-PLANNER-seedK)"
    )


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The RunConfig the flags describe (not yet resolved)."""
    resolve_threads(args, "run")
    check_seed(args.seed)
    return RunConfig(
        robot=args.robot,
        task=args.task,
        model=args.model,
        planner=args.planner,
        controller=args.controller,
        offset_free=not args.no_offset_free,
        offset_window=args.offset_window,
        terminal_cost=not args.no_terminal_cost,
        objective=args.objective,
        seed=args.seed,
        seconds=args.seconds,
        iterations=args.iterations,
        explore_controller=args.explore_controller,
        explore_episodes=args.explore_episodes,
        explore_steps=args.explore_steps,
        sigma=args.sigma,
        obs=args.obs,
        device=args.device,
        torch_threads=args.torch_threads,
        sim_threads=args.sim_threads,
        video=not args.no_video,
        camera=args.camera,
        fps=args.fps,
        width=args.width,
        height=args.height,
        model_options=parse_options(args.model_option, "--model-option"),
        planner_options=parse_options(args.planner_option, "--planner-option"),
    )


def main(args: argparse.Namespace) -> int:
    from mjlearn.experiments.run import run_experiment

    config = config_from_args(args).resolve()
    flown = config.planner if config.controller == "mpc" else config.controller
    out = args.out or Path("runs") / f"{Path(config.robot).stem}-{config.model}-{flown}-seed{config.seed}"
    metrics = run_experiment(
        config, out, progress=sys.stderr.isatty(), log=lambda m: print(m, file=sys.stderr)
    )
    verdict = "SUCCESS" if metrics["success"] else "FAILED"
    print(
        f"{verdict}: {metrics['robot']} {metrics['task']} with {config.flyer} on {metrics['model']}: "
        f"{metrics['seconds_aloft']:.2f} s aloft ({metrics['end_reason']}), position RMS "
        f"{metrics['pos_rms_m'] * 100:.2f} cm, tilt RMS {metrics['tilt_rms_rad']:.3f} rad, yaw drift "
        f"{metrics['yaw_drift_rad']:.3f} rad, {metrics['decision_ms_median']:.1f} ms/decision, "
        f"data {metrics['data_seconds']:.2f} s, wall {metrics['wall_s']:.0f} s -> {out}"
    )
    return 0 if metrics["success"] else 1
