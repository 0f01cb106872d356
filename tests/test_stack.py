"""The full stack end to end: `mjlearn run` flies, is reproducible, and loses nothing when killed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment
from mjlearn.fileio import is_partial
from mjlearn.models import load_model

SMALL = dict(robot="crazyflie", model="mlp", seconds=2.0, explore_episodes=8, model_options=(("epochs", 40),))
OUTPUTS = (
    "config.json",
    "data.npz",
    "model.pt",
    "flight.npz",
    "flight.mp4",
    "flight.png",
    "prediction.png",
    "metrics.json",
)


def test_mjlearn_run_flies_the_crazyflie_on_a_learned_mlp(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--robot", "crazyflie", "--model", "mlp", "--seconds", "3", "--out", str(out)])
    summary = capsys.readouterr().out
    assert code == 0, summary
    assert summary.startswith("SUCCESS")
    for name in OUTPUTS:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "success",
        "seconds_aloft",
        "pos_rms_m",
        "tilt_rms_rad",
        "yaw_drift_rad",
        "mpc_ms_median",
        "data_seconds",
        "model",
        "planner",
        "seed",
    ):
        assert key in metrics, key
    assert metrics["success"] and metrics["seconds_aloft"] == pytest.approx(3.0)
    assert metrics["pos_rms_m"] <= 0.05
    assert metrics["data_seconds"] <= 30.0  # the Crazyflie's exploration budget
    assert metrics["planner"] == "cem" and metrics["model"] == "mlp"  # the Crazyflie's default
    config = json.loads((out / "config.json").read_text())
    assert config["robot"] == "crazyflie" and config["explore_episodes"] == 15 and config["mjlearn_version"]
    assert config["model_options"] == {"epochs": 300, "invariant_inputs": True}  # resolved stack defaults


def test_run_defaults_match_the_packages_defaults():
    from mjlearn.planners import default_planner
    from mjlearn.robots import load_robot

    for robot in ("crazyflie", "ionocraft"):
        assert RunConfig(robot=robot).resolve().planner == default_planner(load_robot(robot))


def test_same_seed_same_bytes_same_model_same_metrics(tmp_path):
    config = RunConfig(**{**SMALL, "seconds": 0.6, "video": False})
    first = run_experiment(config, tmp_path / "a")
    second = run_experiment(config, tmp_path / "b")
    for name in ("data.npz", "flight.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    models = [load_model(tmp_path / run / "model.pt") for run in ("a", "b")]
    data = Dataset.load(tmp_path / "a" / "data.npz")
    x, u, _ = data.transitions()
    with torch.inference_mode():
        predictions = [m.predict(torch.from_numpy(x), torch.from_numpy(u)).numpy() for m in models]
    np.testing.assert_array_equal(predictions[0], predictions[1])
    timing = {"mpc_ms_median", "wall_s", "rounds"}
    assert {k: v for k, v in first.items() if k not in timing} == {
        k: v for k, v in second.items() if k not in timing
    }


def test_iterations_add_flown_data_and_refit(tmp_path):
    config = RunConfig(**{**SMALL, "seconds": 0.4, "video": False, "iterations": 1})
    metrics = run_experiment(config, tmp_path)
    assert [r["round"] for r in metrics["rounds"]] == [0, 1]
    first_flight = int(round(metrics["rounds"][0]["seconds_aloft"] / 0.02))
    explored = Dataset.load(tmp_path / "data.npz").n_transitions
    assert metrics["data_transitions"] == explored + first_flight


def mjlearn_run(*flags: str) -> list[str]:
    """argv of `mjlearn run` on the Crazyflie in a fresh interpreter."""
    return [sys.executable, "-m", "mjlearn", "run", "--robot", "crazyflie", *flags]


def _readable(path: Path) -> bool:
    if path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".npz":
        Dataset.load(path)
    elif path.suffix == ".pt":
        load_model(path)
    return True


def test_killing_mjlearn_run_leaves_finished_outputs_intact(tmp_path):
    """SIGKILL at several moments: every file under a final name is complete, none is partial."""
    argv = mjlearn_run("--seconds", "2", "--explore-episodes", "8", "--model-option", "epochs=40")
    rng = np.random.default_rng(0)
    seen: set[str] = set()
    for attempt, delay in enumerate(sorted(rng.uniform(3.0, 14.0, 4))):
        out = tmp_path / f"kill{attempt}"
        process = subprocess.Popen(
            [*argv, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
        names = sorted(os.listdir(out)) if out.exists() else []
        for name in names:
            if is_partial(name):
                continue  # a temporary name: never a final output
            assert name in OUTPUTS, name
            assert _readable(out / name), name
            seen.add(name)
    assert "config.json" in seen  # at least the early outputs were reached


def test_sigint_ends_mjlearn_run_cleanly(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        mjlearn_run(
            "--seconds",
            "60",
            "--explore-episodes",
            "4",
            "--model-option",
            "epochs=5",
            "--no-video",
            "--out",
            str(out),
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / "model.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert "interrupted" in err and "Traceback" not in err
    assert _readable(out / "data.npz") and _readable(out / "model.pt")
    assert not [n for n in os.listdir(out) if is_partial(n)]
