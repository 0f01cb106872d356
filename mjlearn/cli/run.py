"""`mjlearn run`: the full stack in one command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjlearn.cli.args import (
    add_mpc_correction_flags,
    add_option_flags,
    add_thread_flags,
    check_seed,
    defaults,
    parse_options,
    resolve_threads,
)
from mjlearn.errors import EXIT_ENVIRONMENT, EXIT_FAILED
from mjlearn.experiments.config import FLIGHT_CONTROLLERS, PLANNER_FREE, POLICY_CONTROLLERS, RunConfig

HELP = "explore -> fit a model -> fly the true robot with MPC (or a policy) on it -> metrics, plots and video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument("--no-video", action="store_true", help="skip flight.mp4")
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


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of every RunConfig field but the video switch (`mjlearn study` takes them as its base)."""
    d = defaults(RunConfig)
    parser.add_argument("--robot", default=d.robot, help="robot name or MJCF path (default: %(default)s)")
    parser.add_argument("--task", default=d.task, help="hover or fly-out (default: %(default)s)")
    parser.add_argument(
        "--model",
        default=d.model,
        help="lstsq, mlp, ensemble, structured, gp, physics, residual or oracle (default: %(default)s)",
    )
    parser.add_argument(
        "--planner",
        default=None,
        help="shooting, random, cem, mppi or icem (default: the robot's stack default: mppi for the MPC of "
        "crazyflie and the realistic variants, random otherwise)",
    )
    parser.add_argument(
        "--controller",
        default=d.controller,
        choices=FLIGHT_CONTROLLERS,
        help="what flies: mpc; a policy trained on the model: distill (DAgger from the MPC) or bptt "
        "(gradient through the model); lqr (--model oracle: MuJoCo's linearisation; --model lstsq: the "
        "fit); pid (--model oracle) (default: %(default)s)",
    )
    add_mpc_correction_flags(parser)
    parser.add_argument("--objective", default=None, help="MPC cost (default: the task's)")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument(
        "--robot-seed",
        type=int,
        default=None,
        help="the airframe: a realistic variant's randomised physics, drawn once from this seed and "
        "flown in every episode (default: --seed)",
    )
    parser.add_argument(
        "--seconds", type=float, default=None, help="flight length (default: the robot's episode)"
    )
    parser.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="model-based RL rounds: each flies a training flight from a new start and refits on it "
        "(default: the robot's stack default: 8 for the MLP and ensemble MPC of crazyflie_real, 0 otherwise)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=d.eval_episodes,
        metavar="K",
        help="evaluation flights from held-out starts; the run succeeds when all K do (default: %(default)s)",
    )
    parser.add_argument(
        "--explore-controller", default=d.explore_controller, help="pid-noise, pid, random or uniform"
    )
    parser.add_argument(
        "--explore-episodes", type=int, default=None, help="default: the robot's exploration budget"
    )
    parser.add_argument(
        "--explore-steps", type=int, default=None, help="default: the robot's stack default, else 100"
    )
    parser.add_argument(
        "--sigma", type=float, default=None, help="exploration noise (N); default: the robot's"
    )
    parser.add_argument(
        "--obs", default=d.obs, help="observation set the model learns on: full, imu or variables"
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=d.noise,
        help="sensor noise std in exploration and flight, each variable in its units (default: the robot's: 0 for the ideal robots)",
    )
    parser.add_argument("--device", default=d.device, help="cpu, cuda or auto")
    add_thread_flags(
        parser,
        torch_default=d.torch_threads,
        sim_help="MuJoCo threads of the oracle's rollouts (default: all cores)",
        deprecated_threads="torch",
    )
    parser.add_argument(
        "--oracle-physics-steps",
        type=int,
        default=None,
        metavar="N",
        help="oracle integration steps per control step (default: the robot's stack default, else exact)",
    )
    parser.add_argument(
        "--compute-delay",
        action="store_true",
        help="delay each MPC action by the whole control periods its decision took (off by default)",
    )
    parser.add_argument("--camera", default=d.camera)
    parser.add_argument("--fps", type=int, default=d.fps)
    parser.add_argument("--width", type=int, default=d.width)
    parser.add_argument("--height", type=int, default=d.height)
    add_option_flags(parser, policy=True)


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The RunConfig the flags describe (not yet resolved)."""
    resolve_threads(args, "run")
    check_seed(args.seed)
    if args.robot_seed is not None:
        check_seed(args.robot_seed, "--robot-seed")
    return RunConfig(
        robot=args.robot,
        task=args.task,
        model=args.model,
        planner=args.planner,
        offset_free=args.offset_free,
        offset_window=args.offset_window,
        terminal_cost=args.terminal_cost,
        lqr_guide=args.lqr_guide,
        objective=args.objective,
        seed=args.seed,
        robot_seed=args.robot_seed,
        seconds=args.seconds,
        iterations=args.iterations,
        eval_episodes=args.eval_episodes,
        explore_controller=args.explore_controller,
        explore_episodes=args.explore_episodes,
        explore_steps=args.explore_steps,
        sigma=args.sigma,
        obs=args.obs,
        noise=args.noise,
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
        compute_delay=args.compute_delay,
        oracle_physics_steps=args.oracle_physics_steps,
        controller=args.controller,
        policy_options=parse_options(args.policy_option, "--policy-option"),
    )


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
