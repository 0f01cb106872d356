"""The full stack: explore -> fit -> fly the true robot with MPC on the model -> evaluate.

`run_experiment(config, out_dir)` writes, in order, each file atomically:
config.json (resolved), data.npz, model.pt, flight.npz, flight.mp4, flight.png, prediction.png and
metrics.json last (its presence marks a complete run).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

import mjlearn
from mjlearn.collect import CollectConfig, collect
from mjlearn.data import Dataset
from mjlearn.device import resolve_device
from mjlearn.dynamics import is_oracle
from mjlearn.evaluation import flight_plots, open_loop
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import fly, hover_target
from mjlearn.fileio import write_json
from mjlearn.models import make_model
from mjlearn.robots import Robot


def run_experiment(config: RunConfig, out_dir: Path, progress: bool = False, log=None) -> dict:
    """Run the full stack for one config; return metrics (also written to out_dir/metrics.json)."""
    say = log or (lambda message: None)
    config = config.resolve()
    robot = config.robot_spec()
    device = resolve_device(config.device)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "config.json", {"mjlearn_version": mjlearn.__version__, **config.to_json()})
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.torch_threads)
    started = time.perf_counter()

    model, data, fit_info = None, None, {}
    if not is_oracle(config.model):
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
                seed=config.seed,
            ),
            progress=progress,
        )
        data.save(out_dir / "data.npz")
        say(f"fitting {config.model} on {data.n_transitions} transitions ({data.seconds:.2f} s of flight)")
        model, fit_info = _fit(config, data, device, progress)
        model.save(out_dir / "model.pt")

    rounds = []
    for round_index in range(config.iterations + 1):
        last = round_index == config.iterations
        say(f"flying {config.seconds:g} s with {config.flyer} on {config.model} (round {round_index})")
        flight = fly(config, robot, model, device, video=last and config.video)
        rounds.append({"round": round_index, **flight.metrics})
        if not last:
            data = data.concatenate(flight.dataset)
            model, fit_info = _fit(config, data, device, progress)
            model.save(out_dir / "model.pt")

    flight.dataset.save(out_dir / "flight.npz")
    if flight.frames:
        from mjlearn.render import write_video

        write_video(out_dir / "flight.mp4", flight.frames, fps=config.fps)
    target = hover_target(robot)
    states, _, actions = flight.dataset.episode(0)
    title = f"{robot.name} {config.task}: {config.flyer} on {config.model} (seed {config.seed})"
    flight_plots.plot_flight(out_dir / "flight.png", robot, states, actions, target, title)
    if model is not None:
        _plot_prediction(out_dir / "prediction.png", robot, model, flight.dataset, title)

    metrics = {
        **flight.metrics,
        "model": config.model,
        "planner": config.planner,
        "controller": config.controller,
        "offset_free": config.offset_free,
        "robot": robot.name,
        "task": config.task,
        "seed": config.seed,
        "data_seconds": float(data.seconds) if data is not None else 0.0,
        "data_transitions": int(data.n_transitions) if data is not None else 0,
        "fit": fit_info,
        "rounds": rounds,
        "wall_s": time.perf_counter() - started,
    }
    write_json(out_dir / "metrics.json", metrics)
    return metrics


def _fit(config: RunConfig, data: Dataset, device: torch.device, progress: bool):
    train, validation = data.split((0.85, 0.15), seed=config.seed) if data.n_episodes >= 2 else (data, None)
    model = make_model(
        config.model,
        robot=data.robot,
        variables=data.variables,
        seed=config.seed,
        device=str(device),
        **dict(config.model_options),
    )
    history = model.fit(train, validation, progress=progress)
    return model, _summarise_fit(history)


def _summarise_fit(history) -> dict:
    if not isinstance(history, dict):
        return {}
    return {k: v for k, v in history.items() if isinstance(v, (int, float, str, bool))}


def _plot_prediction(path: Path, robot: Robot, model, flight: Dataset, title: str) -> None:
    states, observations, actions = flight.episode(0)
    horizon = min(20, max(1, actions.shape[0] // 5))
    starts = np.linspace(0, max(0, actions.shape[0] - horizon), 6).astype(int)
    predictions = [(int(s), open_loop(model, observations[s], actions[s : s + horizon])) for s in starts]
    flight_plots.plot_prediction(
        path, robot, tuple(model.variables), observations, predictions, f"{title}: predicted vs flown"
    )
