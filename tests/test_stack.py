"""The full stack end to end: `mjlearn run` flies, is reproducible, and loses nothing when killed
(Ctrl-C at every stage: tests/test_interrupts.py)."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest
import torch
from processes import Child, mjlearn_argv

from mjlearn.cli import main
from mjlearn.core.fileio import is_partial, write_json
from mjlearn.data import Dataset
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment
from mjlearn.models import load_model

SMALL = dict(robot="crazyflie", model="mlp", seconds=2.0, explore_episodes=8, model_options=(("epochs", 40),))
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
    assert metrics["planner"] == "mppi" and metrics["model"] == "mlp"  # the Crazyflie's MPC default
    config = json.loads((out / "config.json").read_text())
    assert config["robot"] == "crazyflie" and config["explore_episodes"] == 15 and config["mjlearn_version"]
    assert config["model_options"] == {"epochs": 300, "invariant_inputs": True, "linear_skip": True}


def test_run_defaults_match_the_packages_defaults():
    from mjlearn.mpc.planners import DEFAULT_PLANNER

    assert RunConfig().resolve().planner == DEFAULT_PLANNER  # the ideal Ionocraft has no stack planner


def test_the_crazyflies_stronger_planner_is_for_its_mpc_flights_only():
    def resolved(**fields) -> tuple[str, dict]:
        config = RunConfig(robot="crazyflie", **fields).resolve()
        return config.planner, dict(config.planner_options)

    tuned = {"samples": 1000, "sigma": 0.001, "horizon": 7}
    assert resolved() == ("mppi", tuned)  # as measured on its MPC flights
    assert resolved(model="oracle") == ("mppi", tuned)  # the upper bound plans alike
    assert resolved(controller="distill") == ("random", {})  # a policy's labelling MPC: as measured
    assert resolved(planner_options=(("samples", 64),)) == ("mppi", {**tuned, "samples": 64})  # flags win
    assert resolved(planner="cem")[0] == "cem"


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
    timing = {"mpc_ms_median", "decision_ms_median", "realtime_factor", "wall_s", "rounds"}

    def untimed(metrics: dict) -> dict:
        flights = [untimed(flight) for flight in metrics.get("eval_flights", [])]
        return {k: v for k, v in metrics.items() if k not in timing} | (
            {"eval_flights": flights} if flights else {}
        )

    assert untimed(first) == untimed(second)


def test_iterations_add_flown_data_and_refit(tmp_path):
    config = RunConfig(**{**SMALL, "seconds": 0.4, "video": False, "iterations": 1})
    metrics = run_experiment(config, tmp_path)
    assert [r["round"] for r in metrics["rounds"]] == [0]  # one training flight, then the evaluation
    round_flight = int(round(metrics["rounds"][0]["seconds_aloft"] / 0.02))
    data = Dataset.load(tmp_path / "data.npz")  # exploration and the round's flight: what was refit on
    assert data.n_episodes == 8 + 1 and data.lengths[-1] == round_flight
    assert metrics["data_transitions"] == data.n_transitions


def _readable(path: Path) -> bool:
    if path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".npz":
        Dataset.load(path)
    elif path.suffix == ".pt":
        load_model(path)
    return True


@pytest.mark.parametrize("victim", ["flight.mp4", "prediction.png"])
def test_killing_mjlearn_run_leaves_finished_outputs_intact(tmp_path, victim):
    """SIGKILL while an output is being written: every file under a final name is complete, and the
    next write into the folder removes the dead writer's temporary."""
    out = tmp_path / "run"
    flags = ("--seconds", "0.4", "--explore-episodes", "3", "--model-option", "epochs=20", "--out", str(out))
    child = Child(mjlearn_argv("run", "--robot", "crazyflie", *flags))

    def writing() -> bool:
        return out.is_dir() and any(is_partial(n) and n.startswith(f".{victim}.") for n in os.listdir(out))

    child.wait_for(writing, f"{victim} being written")
    child.interrupt(signal.SIGKILL)
    assert child.finish() == -signal.SIGKILL
    names = sorted(os.listdir(out))
    finished = [n for n in names if not is_partial(n)]
    assert "metrics.json" not in finished and victim not in finished
    for name in finished:
        assert name in OUTPUTS and _readable(out / name), name
    assert {"config.json", "data.npz", "model.pt", "flight.npz"} <= set(finished)
    write_json(out / "config.json", {"the next run": "starts"})
    assert not [n for n in os.listdir(out) if is_partial(n)]
