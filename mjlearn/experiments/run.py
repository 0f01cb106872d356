"""The full stack: explore -> fit -> (fly a training flight, refit) x rounds -> evaluate on held-out starts.

`run_experiment(config, out_dir)` writes, in order, each file atomically:
config.json (resolved), data.npz, model.pt (both again after each model-based RL round: data.npz
holds every transition the model in model.pt was trained on), policy.pt (a trained policy's flights:
--controller distill or bptt), flight.npz (the evaluation flights only), flight.mp4, flight.png,
prediction.png (the first evaluation flight) and metrics.json last (its presence marks a complete run).

The evaluation is held out by construction (`mjlearn.experiments.seeds`): its `eval_episodes` flights
start from initial states, and read sensor streams, that no exploration episode and no training flight
used, and they never enter the data. The run succeeds when every evaluation flight does.

Everything the run will use is checked before the first episode (`check_run`): names and values (the
config itself, its memory budget included), the output folder and every file name in it, and with
video the camera, the image size, a GL context and ffmpeg. A run into an existing folder first removes
that folder's metrics.json, so a folder is complete only when its own run finished. An exploration cut
short (Ctrl-C, memory) stops the run before any fit, the episodes flown kept in data.npz. The late
steps (video, plots) cannot cost the results: a failure there is recorded in metrics.json under
`failed_outputs` (file name -> reason) and metrics.json is written all the same.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjlearn.controllers.policy_file import save_policy
from mjlearn.core.device import resolve_device
from mjlearn.core.fileio import check_output_dir, check_output_file, make_dir, remove_output, write_json
from mjlearn.data import Dataset
from mjlearn.errors import EnvironmentIOError, MjlearnError
from mjlearn.evaluation import episode_open_loop, flight_plots
from mjlearn.experiments.collect import STOPPED_BY_MEMORY, CollectConfig, CollectSummary, collect
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import Flight, fly
from mjlearn.experiments.seeds import RunSeeds, run_seeds
from mjlearn.models import make_model
from mjlearn.models.train_log import require_tensorboard, tensorboard_logging
from mjlearn.mpc.dynamics import is_oracle
from mjlearn.robots import Robot
from mjlearn.suite import task_inputs

OUTPUTS = (
    "config.json",
    "data.npz",
    "model.pt",
    "train_log.csv",
    "flight.npz",
    "flight.mp4",
    "flight.png",
    "prediction.png",
    "metrics.json",
)
METRICS_FILE = "metrics.json"  # written last: its presence marks a complete run
PREDICTION_SECONDS = 0.4  # each open-loop branch of prediction.png (a fifth of a flight at most)


def check_run(config: RunConfig, out_dir: Path) -> None:
    """Everything a resolved config's run needs that the config itself cannot know: the output paths,
    and with video a camera, image size, GL context and ffmpeg (the memory of every stage, the
    planner's included, is the config's own check: `mjlearn.experiments.run_budget`).

    Raises OutputPathError / ConfigError (exit 2) or EnvironmentIOError (exit 4).
    """
    check_output_dir(out_dir)
    for name in OUTPUTS:
        check_output_file(Path(out_dir) / name)
    if config.video:
        from mjlearn.sim.render import VideoConfig, check_video

        check_video(
            config.robot_spec().model(), VideoConfig(config.camera, config.fps, config.width, config.height)
        )


def run_experiment(
    config: RunConfig, out_dir: Path, progress: bool = False, log=None, tensorboard: Path | None = None
) -> dict:
    """Run the full stack for one config; return metrics (also written to out_dir/metrics.json).

    Network models write train_log.csv beside model.pt; with `tensorboard` each fit also logs its
    epochs for TensorBoard under tensorboard/round-K (K = 0 for the first fit).

    Raises MjlearnError subclasses before any work when something the run needs is wrong or missing
    (see `check_run`), KeyboardInterrupt when interrupted (exploration included), and
    EnvironmentIOError when memory ran out while exploring (the episodes flown kept in data.npz).
    """
    run = prepare_run(config, out_dir, progress, log, tensorboard)
    return finish_run(run, evaluate(run))


@dataclass
class PreparedRun:
    """A run up to its evaluation flights: explored, fitted, its rounds of model-based RL flown."""

    config: RunConfig  # resolved
    robot: Robot
    device: torch.device
    out_dir: Path
    seeds: RunSeeds
    model: object | None  # the fitted model (None for the oracle)
    data: Dataset | None
    fit_info: dict
    rounds: list[dict]
    started: float  # perf_counter at the start of the work
    say: Callable[[str], None]


def prepare_run(
    config: RunConfig, out_dir: Path, progress: bool = False, log=None, tensorboard: Path | None = None
) -> PreparedRun:
    """Everything of `run_experiment` before the evaluation flights (which `evaluate` flies, or
    lockstep flights fly several runs' of together: mjlearn.experiments.lockstep); raises as it does."""
    run = explore_run(config, out_dir, progress, log, tensorboard)
    model, fit_info = None, {}
    if run.data is not None:
        model, fit_info = _fit(run.config, run.data, run.device, progress, tensorboard, 0, run.say)
    return fitted_run(run, model, fit_info, progress, tensorboard)


def explore_run(
    config: RunConfig, out_dir: Path, progress: bool = False, log=None, tensorboard: Path | None = None
) -> PreparedRun:
    """`prepare_run` up to its first fit: checked, config.json written, explored (data.npz; none for
    the oracle), no model yet (lockstep batches fit several runs' models at once in between)."""
    say = log or (lambda message: None)
    if tensorboard is not None:
        require_tensorboard(tensorboard)
    config = config.resolve()
    robot = config.robot_spec()
    device = resolve_device(config.device)
    out_dir = Path(out_dir)
    check_run(config, out_dir)
    make_dir(out_dir)
    remove_output(out_dir / METRICS_FILE)  # the folder is complete again only when this run finishes
    write_json(out_dir / "config.json", config.record())
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.torch_threads)
    started = time.perf_counter()
    explored = 0 if is_oracle(config.model) else config.explore_episodes
    seeds = run_seeds(config.seed, explored, config.iterations, config.eval_episodes)
    data = None if is_oracle(config.model) else _explore(config, out_dir, progress, say)
    return PreparedRun(config, robot, device, out_dir, seeds, None, data, {}, [], started, say)


def fitted_run(
    run: PreparedRun, model, fit_info: dict, progress: bool = False, tensorboard: Path | None = None
) -> PreparedRun:
    """An explored run after its first fit (`model`: None for the oracle): model.pt, then its rounds
    of model-based RL."""
    if model is not None:
        model.save(run.out_dir / "model.pt")
    rounds, model, data, fit_info = _rounds(
        run.config,
        run.seeds,
        model,
        run.data,
        fit_info,
        run.out_dir,
        run.device,
        progress,
        tensorboard,
        run.say,
    )
    return dataclasses.replace(run, model=model, data=data, fit_info=fit_info, rounds=rounds)


def evaluate(run: PreparedRun) -> list[Flight]:
    """The evaluation flights from held-out starts, one after another."""
    config = run.config
    run.say(
        f"flying {config.eval_episodes} evaluation flight(s) of {config.seconds:g} s with "
        f"{describe_controller(config)} from held-out starts"
    )
    return fly(
        config, run.robot, run.model, run.device, run.seeds.evaluation, config.video, run.data, run.say
    )


def finish_run(run: PreparedRun, flights: list[Flight]) -> dict:
    """Save the evaluation flights (flight.npz, a policy's policy.pt), the video and plots, and the
    metrics (metrics.json, last); return the metrics."""
    config, robot, data, out_dir, say = run.config, run.robot, run.data, run.out_dir, run.say
    if flights[0].policy is not None:
        save_policy(flights[0].policy, out_dir / "policy.pt")
    flights[0].dataset.concatenate(*(f.dataset for f in flights[1:])).save(out_dir / "flight.npz")
    failed = _late_outputs(config, robot, run.model, flights[0], out_dir, say)
    metrics = {
        **flights[0].metrics,
        **evaluation_metrics(flights, run.seeds),
        "model": config.model,
        "planner": config.planner,
        "controller": config.controller,
        "offset_free": config.offset_free,
        "robot": robot.name,
        "task": config.task,
        "seed": config.seed,
        "robot_seed": config.robot_seed,
        "data_seconds": float(data.seconds) if data is not None else 0.0,
        "data_transitions": int(data.n_transitions) if data is not None else 0,
        "fit": run.fit_info,
        "rounds": run.rounds,
        "failed_outputs": failed,
        "wall_s": time.perf_counter() - run.started,
    }
    write_json(out_dir / METRICS_FILE, metrics)
    return metrics


def _rounds(
    config: RunConfig,
    seeds: RunSeeds,
    model,
    data: Dataset,
    fit_info: dict,
    out_dir: Path,
    device: torch.device,
    progress: bool,
    tensorboard: Path | None,
    say,
) -> tuple[list[dict], object, Dataset, dict]:
    """Model-based RL: each round flies a training flight from its own new start, adds it to the data
    (data.npz) and refits (model.pt). Returns (the rounds' flight metrics, model, data, fit summary)."""
    rounds = []
    for round_index, start in enumerate(seeds.training):
        say(
            f"round {round_index}: flying {config.seconds:g} s with {describe_controller(config)} to train on"
        )
        (flight,) = fly(config, config.robot_spec(), model, device, [start], video=False, data=data, log=say)
        rounds.append({"round": round_index, "seeds": list(start), **flight.metrics})
        # a tracking flight's reference channels are dropped where the data have none (hover exploration)
        data = data.concatenate(flight.dataset.with_channels(data.meta.channels))
        data.save(out_dir / "data.npz")
        model, fit_info = _fit(config, data, device, progress, tensorboard, round_index + 1)
        model.save(out_dir / "model.pt")
    return rounds, model, data, fit_info


def _explore(config: RunConfig, out_dir: Path, progress: bool, say) -> Dataset:
    """The exploration episodes (as `mjlearn collect` flies them, on the run's airframe), saved as data.npz."""
    say(
        f"exploring: {config.explore_episodes} episodes x {config.explore_steps} steps ({config.explore_controller})"
    )
    data, summary = collect(
        CollectConfig(
            robot=config.robot,
            controller=config.explore_controller,
            episodes=config.explore_episodes,
            steps=config.explore_steps,
            sigma=config.sigma,
            obs=config.obs,
            noise=config.noise,
            seed=config.seed,
            robot_seed=config.robot_seed,
        ),
        progress=progress,
    )
    _stop_if_cut_short(summary, data, out_dir / "data.npz")
    data.save(out_dir / "data.npz")
    return data


def _stop_if_cut_short(summary: CollectSummary, data: Dataset, path: Path) -> None:
    """A run never fits on an exploration cut short: collect returns quietly on Ctrl-C or when memory
    runs out, and the run stops there, the episodes flown written to `path` (marked interrupted).

    Raises KeyboardInterrupt (Ctrl-C) or EnvironmentIOError (exit 4: out of memory).
    """
    if summary.stopped_by is None:
        return
    kept = f"no episode finished; {path} not written"
    if data.n_episodes:
        data.save(path)
        kept = f"{path} holds the {data.n_episodes} finished (marked interrupted)"
    if summary.stopped_by == STOPPED_BY_MEMORY:
        raise EnvironmentIOError(
            f"out of memory after {summary.episodes} of {summary.requested} exploration episodes, "
            f"before any fit: {kept}; ask for fewer --explore-episodes or free memory"
        )
    raise KeyboardInterrupt


def evaluation_metrics(flights: list[Flight], seeds: RunSeeds) -> dict:
    """The run's verdict over its evaluation flights: `success` when all succeeded, the success rate, and
    the median and worst position RMS of the flights that succeeded (a failed flight's RMS covers only
    the time it flew; None when none succeeded), with every flight's metrics and seeds."""
    held = [f.metrics["pos_rms_m"] for f in flights if f.metrics["success"]]
    return {
        "success": len(held) == len(flights),
        "eval_episodes": len(flights),
        "eval_successes": len(held),
        "success_rate": len(held) / len(flights),
        "pos_rms_median_m": float(np.median(held)) if held else None,
        "pos_rms_worst_m": float(max(held)) if held else None,
        "eval_seeds": [list(f.seeds) for f in flights],
        "train_episode_seeds": [list(episode) for episode in seeds.trained_on],
        "eval_flights": [{"seeds": list(f.seeds), **f.metrics} for f in flights],
    }


def _late_outputs(config: RunConfig, robot: Robot, model, flight, out_dir: Path, say) -> dict[str, str]:
    """Write the video and the plots, each on its own: a failure is returned (file name -> reason), not
    raised, so that metrics.json is written whatever happens here."""
    title = f"{robot.name} {config.task}: {describe_controller(config)} (seed {config.seed})"
    states, _, actions = flight.dataset.episode(0)
    steps = {}
    if flight.frames:
        from mjlearn.sim.render import write_video

        steps["flight.mp4"] = lambda path: write_video(path, flight.frames, fps=config.fps)
    steps["flight.png"] = lambda path: flight_plots.plot_flight(
        path,
        robot,
        states,
        actions,
        robot.hover_position,
        title,
        reference=task_inputs(robot, config.task, dict(config.task_options), len(states)).get("reference"),
    )
    if model is not None:
        steps["prediction.png"] = lambda path: _plot_prediction(path, robot, model, flight.dataset, title)
    failed = {}
    for name, write in steps.items():
        try:
            write(out_dir / name)
        except Exception as error:  # whatever broke, the results are kept
            failed[name] = _reason(error)
            say(f"{name} not written: {failed[name]}")
    return failed


def _reason(error: Exception) -> str:
    text = " ".join(str(error).split())
    return text if isinstance(error, MjlearnError) else f"{type(error).__name__}: {text}"


def describe_controller(config: RunConfig) -> str:
    """What flies, in words: "random MPC on mlp", "policy distilled from random MPC on mlp", ..."""
    mpc = f"{config.planner} MPC on {config.model}"
    return {
        "distill": f"policy distilled from {mpc}",
        "bptt": f"bptt policy on {config.model}",
        "lqr": f"LQR on {config.model}",
        "pid": "PID",
        "position-pid": "position PID",
        "sb3": f"stable-baselines3 policy {config.sb3_policy}",
    }.get(config.controller, mpc)


def _fit(
    config: RunConfig,
    data: Dataset,
    device: torch.device,
    progress: bool,
    tensorboard: Path | None = None,
    round_index: int = 0,
    say=None,
):
    if say is not None:
        say(f"fitting {config.model} on {data.n_transitions} transitions ({data.seconds:.2f} s of flight)")
    model, train, validation = new_model(config, data, device)
    with tensorboard_logging(Path(tensorboard) / f"round-{round_index}" if tensorboard else None):
        history = model.fit(train, validation, progress=progress)
    return model, summarise_fit(history)


def new_model(config: RunConfig, data: Dataset, device: torch.device) -> tuple:
    """The run's model, unfitted, and the data it fits to: (model, training, validation or None)."""
    train, validation = data.split((0.85, 0.15), seed=config.seed) if data.n_episodes >= 2 else (data, None)
    model = make_model(
        config.model,
        robot=data.robot,
        variables=data.variables,
        seed=config.seed,
        device=str(device),
        **dict(config.model_options),
    )
    return model, train, validation


def summarise_fit(history) -> dict:
    """A fit's history as metrics.json's `fit` records it: its scalars."""
    if not isinstance(history, dict):
        return {}
    return {k: v for k, v in history.items() if isinstance(v, (int, float, str, bool))}


def _plot_prediction(path: Path, robot: Robot, model, flight: Dataset, title: str) -> None:
    states, observations, actions = flight.episode(0)
    # each branch spans the same time on every robot: 20 steps were 0.4 s of the Crazyflie's flight but
    # 20 ms of the Ionocraft's, dots on a 5 s axis
    horizon = max(1, min(round(PREDICTION_SECONDS / robot.control_dt), actions.shape[0] // 5))
    first = model.action_delay  # the first step whose acting action the flight recorded
    starts = np.linspace(first, max(first, actions.shape[0] - horizon), 6).astype(int)
    predictions = [(int(s), episode_open_loop(model, observations, actions, s, horizon)) for s in starts]
    flight_plots.plot_prediction(
        path, robot, tuple(model.variables), observations, predictions, f"{title}: predicted vs flown"
    )
