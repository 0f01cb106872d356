"""`mjlearn rollout`: fly one episode of a task with a controller, summarise it, optionally film it."""

from __future__ import annotations

import argparse

from mjlearn import suite
from mjlearn.cli.args import check_seed
from mjlearn.controllers.registry import CONTROLLERS, make_controller
from mjlearn.errors import check_positive
from mjlearn.evaluation import flight_metrics
from mjlearn.loop import run_episode
from mjlearn.recorder import Recorder
from mjlearn.render import VideoConfig, VideoRecorder, check_video, check_video_path
from mjlearn.robots import load_robot

HELP = "fly one episode (e.g. PID hover), print how it went and optionally write an mp4"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    video = VideoConfig()
    parser.add_argument("--robot", default="crazyflie", help="robot name or path to an MJCF .xml")
    parser.add_argument("--task", default="hover", help=f"task: {', '.join(sorted(suite.TASKS))}")
    parser.add_argument("--controller", default="pid", help=f"controller: {', '.join(CONTROLLERS)}")
    parser.add_argument("--seconds", type=float, help="simulated seconds (default: the robot's episode)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the initial state and the controller")
    parser.add_argument("--video", metavar="OUT.mp4", help="write an mp4 of the flight here")
    parser.add_argument("--camera", default=video.camera, help="camera name in the MJCF")
    parser.add_argument("--fps", type=float, default=video.fps, help="video frames per simulated second")
    parser.add_argument("--width", type=int, default=video.width, help="video width, pixels")
    parser.add_argument("--height", type=int, default=video.height, help="video height, pixels")


def main(args: argparse.Namespace) -> int:
    check_seed(args.seed)
    robot = load_robot(args.robot)
    seconds = robot.param("episode_seconds") if args.seconds is None else args.seconds
    check_positive("--seconds", seconds)
    env = suite.load(args.robot, args.task, task_kwargs={"random": args.seed})
    controller = make_controller(args.controller, robot, target=env.task.target, seed=args.seed)
    recorder = Recorder()
    callbacks = [recorder]
    if args.video:  # everything the video needs is checked before the flight
        config = VideoConfig(args.camera, args.fps, args.width, args.height)
        check_video_path(args.video)
        check_video(robot.model(), config, without="leave out --video")
        video = VideoRecorder(config)
        callbacks.append(video)
    record = run_episode(env, controller, callbacks, seconds=seconds)
    metrics = flight_metrics(robot, args.task, recorder.dataset().states, record, env.task.target, seconds)
    print(
        f"{robot.name} {args.task} with {args.controller} (seed {args.seed}): flew {record.seconds:.3f} s "
        f"of {seconds:.3f} s, ended by {record.end_reason}"
        + (f" ({record.message})" if record.message else "")
    )
    print(
        f"altitude error RMS {metrics['alt_rms_m']:.4g} m (max {metrics['alt_max_m']:.4g} m), "
        f"tilt RMS {metrics['tilt_rms_rad']:.4g} rad (max {metrics['tilt_max_rad']:.4g} rad), "
        f"clipped actions {record.clipped_actions}"
    )
    if args.video:
        path = video.write(args.video)
        print(f"video {path}: {len(video.frames)} frames, {args.width}x{args.height}, {args.fps:g} fps")
    return 0
