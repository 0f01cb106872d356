"""`mjlearn rollout`: fly one episode of a task with a controller, summarise it, optionally film it.

`--controller policy --policy DIR/policy.pt` flies a policy trained by `mjlearn run --controller
distill|bptt`, through the robot's sensor models (noise, bias, rate, attitude filter, as `run` flies
it) of the observation set it was trained on; the robot defaults to the policy's.
"""

from __future__ import annotations

import argparse

from mjlearn import suite
from mjlearn.cli.args import add_task_option_flag, check_seed, parse_options
from mjlearn.controllers.policy import PolicyController
from mjlearn.controllers.policy_file import policy_robot
from mjlearn.controllers.registry import CONTROLLERS, FILE_CONTROLLERS, make_controller
from mjlearn.controllers.timing import TimedController
from mjlearn.core.budgets import check_memory, flight_needs
from mjlearn.errors import ConfigError, check_positive
from mjlearn.evaluation import flight_metrics
from mjlearn.experiments.config import check_task_options
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.sim.render import VideoConfig, VideoRecorder, check_video, check_video_path
from mjlearn.sim.sensors import ObservationModel

HELP = "fly one episode (e.g. PID hover), print how it went and optionally write an mp4"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    video = VideoConfig()
    parser.add_argument(
        "--robot",
        default=None,
        help="robot name or path to an MJCF .xml (default: crazyflie, or the policy's)",
    )
    parser.add_argument("--task", default="hover", help=f"task: {', '.join(sorted(suite.TASKS))}")
    add_task_option_flag(parser)
    parser.add_argument(
        "--controller", default="pid", help=f"controller: {', '.join([*CONTROLLERS, *FILE_CONTROLLERS])}"
    )
    parser.add_argument(
        "--policy",
        metavar="FILE",
        default=None,
        help="policy.pt flown by --controller policy (from mjlearn run), or a stable-baselines3 .zip by --controller sb3",
    )
    parser.add_argument("--seconds", type=float, help="simulated seconds (default: the robot's episode)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the initial state and the controller")
    parser.add_argument("--video", metavar="OUT.mp4", help="write an mp4 of the flight here")
    parser.add_argument("--camera", default=video.camera, help="camera name in the MJCF")
    parser.add_argument("--fps", type=float, default=video.fps, help="video frames per simulated second")
    parser.add_argument("--width", type=int, default=video.width, help="video width, pixels")
    parser.add_argument("--height", type=int, default=video.height, help="video height, pixels")


def main(args: argparse.Namespace) -> int:
    check_seed(args.seed)
    if args.policy is not None and args.controller not in FILE_CONTROLLERS:
        raise ConfigError(
            f"--policy FILE is flown by --controller {' or '.join(FILE_CONTROLLERS)}, not --controller {args.controller}"
        )
    robot_name = args.robot
    if robot_name is None:
        robot_name = policy_robot(args.policy) if args.policy and args.controller == "policy" else "crazyflie"
    robot = load_robot(robot_name)
    seconds = robot.param("episode_seconds") if args.seconds is None else args.seconds
    check_positive("--seconds", seconds)
    video = (args.fps, args.width, args.height) if args.video else None
    check_memory(flight_needs(seconds, robot.control_dt, len(STATE_NAMES), video=video))  # before flying
    options = dict(parse_options(args.task_option, "--task-option"))
    check_task_options(args.task, robot, options)
    env = suite.load(robot_name, args.task, task_kwargs={"random": args.seed, **options})
    controller = make_controller(
        args.controller, robot, target=env.task.target, seed=args.seed, path=args.policy
    )
    observer = None  # the loop's default: the robot's own sensors of the 12-state
    if isinstance(controller, PolicyController):  # the robot's sensors of the set it was trained on
        observer = ObservationModel.for_robot(robot, controller.policy.observation)
    timed = TimedController(controller)
    recorder = Recorder()
    callbacks = [recorder]
    if args.video:  # everything the video needs is checked before the flight
        config = VideoConfig(args.camera, args.fps, args.width, args.height)
        check_video_path(args.video)
        check_video(robot.model(), config, without="leave out --video")
        video = VideoRecorder(config)
        callbacks.append(video)
    record = run_episode(env, timed, callbacks, seconds=seconds, observer=observer, observer_seed=args.seed)
    flown = recorder.dataset()
    inputs = env.task.metric_inputs(len(flown.states))
    metrics = flight_metrics(
        robot, args.task, flown.states, record, env.task.target, seconds, flown.actions, **inputs
    )
    print(
        f"{robot.name} {args.task} with {args.controller} (seed {args.seed}): flew {record.seconds:.3f} s "
        f"of {seconds:.3f} s, ended by {record.end_reason}"
        + (f" ({record.message})" if record.message else "")
    )
    print(
        f"altitude error RMS {metrics['alt_rms_m']:.4g} m (max {metrics['alt_max_m']:.4g} m), "
        f"tilt RMS {metrics['tilt_rms_rad']:.4g} rad (max {metrics['tilt_max_rad']:.4g} rad), "
        f"position RMS {metrics['pos_rms_m']:.4g} m (max {metrics['pos_max_m']:.4g} m), "
        f"clipped actions {record.clipped_actions}, saturated {metrics['saturated_actions']}, "
        f"decision median {timed.decision_ms_median * 1e3:.0f} us"
    )
    if "tracking_rms_m" in metrics:
        print(f"tracking error RMS {metrics['tracking_rms_m']:.4g} m (max {metrics['tracking_max_m']:.4g} m)")
    if "recover_s" in metrics:
        print(
            f"push at {metrics['push_s']:.3f} s, back within the hover bound after {metrics['recover_s']:.3g} s"
        )
    if args.video:
        path = video.write(args.video)
        print(f"video {path}: {len(video.frames)} frames, {args.width}x{args.height}, {args.fps:g} fps")
    return 0
