"""Policies in the full stack: `mjlearn run --controller distill|bptt` flies the true robot with a policy
trained on the learned model, saves it beside the model, and `mjlearn rollout` flies it again."""

from __future__ import annotations

import json

import pytest
import torch
from model_data import one_torch_thread  # noqa: F401  (fixture)

from mjlearn.cli import main
from mjlearn.controllers.policy_file import load_policy
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.experiments.compare import cells
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.robots.state import STATE_NAMES

QUICK = {
    "distill": ["rounds=2", "rollouts=4", "rollout_steps=100", "steps=1500"],
    "bptt": ["iterations=80", "batch_size=64"],
}


@pytest.mark.parametrize("kind", ["distill", "bptt"])
def test_run_flies_a_trained_policy_and_rollout_flies_it_again(kind, tmp_path, capsys):
    out = tmp_path / kind
    argv = ["run", "--robot", "crazyflie", "--model", "lstsq", "--controller", kind, "--seconds", "2"]
    argv += ["--explore-episodes", "8", "--no-video", "--out", str(out)]
    for option in QUICK[kind]:
        argv += ["--policy-option", option]
    code = main(argv)
    summary = capsys.readouterr().out
    assert "us/decision" in summary and "trained in" in summary
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == kind and metrics["eval_episodes"] == 3
    flights = metrics["eval_flights"]  # three held-out starts, each flown the whole 2 s under control:
    assert all(f["seconds_aloft"] == pytest.approx(2.0) for f in flights)  # hover thrust alone leaves
    assert max(f["pos_rms_m"] for f in flights) <= 0.3  # the box from 2 of them (RMS 0.5-1.0 m)
    if kind == "distill":  # the quick distilled policy holds all three within the 15 cm bound
        assert code == 0 and summary.startswith("SUCCESS"), summary  # every start within 15 cm
    # the quick bptt policy (80 steps) does not hold every start within 15 cm: it is not asserted
    assert metrics["policy_train_s"] > 0 and metrics["decision_ms_median"] > 0
    assert metrics["realtime_factor"] == pytest.approx(20.0 / metrics["decision_ms_median"])
    assert "mpc_ms_median" not in metrics  # no MPC flew
    config = json.loads((out / "config.json").read_text())
    assert config["controller"] == kind and config["policy_options"]
    policy = load_policy(out / "policy.pt", robot="crazyflie", variables=STATE_NAMES)
    assert policy.kind == kind and policy.training["seconds"] > 0
    assert (out / "model.pt").is_file() and (out / "flight.png").is_file()

    assert (
        main(["rollout", "--controller", "policy", "--policy", str(out / "policy.pt"), "--seconds", "1"]) == 0
    )
    printed = capsys.readouterr().out
    assert printed.startswith(
        "crazyflie hover with policy (seed 0): flew 1.000 s of 1.000 s, ended by time_limit"
    )


def test_mpc_flights_report_their_decision_time_and_no_policy(tmp_path):
    from mjlearn.experiments.run import run_experiment

    config = RunConfig(robot="crazyflie", model="lstsq", seconds=0.2, explore_episodes=2, video=False)
    metrics = run_experiment(config, tmp_path)
    assert metrics["controller"] == "mpc" and metrics["policy_train_s"] == 0.0
    assert metrics["decision_ms_median"] >= metrics["mpc_ms_median"] > 0
    assert not (tmp_path / "policy.pt").exists()


@pytest.mark.parametrize(
    ("changes", "error", "message"),
    [
        ({"controller": "ppo"}, UnknownNameError, "unknown flight controller 'ppo'"),
        ({"controller": "distill", "model": "oracle"}, ConfigError, "the oracle is none"),
        ({"controller": "bptt", "policy_options": (("rounds", 2),)}, ConfigError, "unknown bptt policy"),
        ({"policy_options": (("rounds", 2),)}, ConfigError, "apply to --controller distill or bptt"),
        ({"controller": "distill", "policy_options": (("lr", -1.0),)}, ConfigError, "distill lr"),
    ],
)
def test_bad_controller_settings_are_refused_up_front(changes, error, message):
    with pytest.raises(error, match=message):
        RunConfig(**{"robot": "crazyflie", **changes})


def test_bad_controller_flags_are_one_line_errors(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--controller", "distill", "--model", "oracle"]) == 2
    assert "the oracle is none" in capsys.readouterr().err
    assert main(["rollout", "--controller", "policy", "--policy", "missing.pt"]) == 3
    assert "does not exist" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_controller_is_an_axis_of_compare():
    config = CompareConfig(
        robots=("crazyflie",),
        models=("lstsq",),
        planners=("random", "cem"),
        controllers=("mpc", "distill", "bptt"),
        seeds=2,
        policy_options=(("rounds", 2), ("iterations", 5)),
    )
    grid = cells(config)
    names = [c.name for c in grid]
    assert len(names) == len(set(names))
    kinds = {(c.config.model, c.config.planner, c.config.controller) for c in grid}
    assert ("oracle", "random", "mpc") in kinds and not any(m == "oracle" and k != "mpc" for m, _, k in kinds)
    assert ("lstsq", "cem", "distill") in kinds and ("lstsq", "cem", "bptt") not in kinds  # bptt: no planner
    assert "crazyflie-lstsq-random-seed0" in names and "crazyflie-lstsq-cem-distill-seed1" in names
    options = {c.config.controller: dict(c.config.policy_options) for c in grid}
    assert options == {"mpc": {}, "distill": {"rounds": 2}, "bptt": {"iterations": 5}}
    with pytest.raises(ConfigError, match="belong to none"):
        CompareConfig(controllers=("mpc", "bptt"), policy_options=(("rounds", 2),))


@pytest.mark.parametrize(
    ("kind", "options"),
    [
        ("distill", (("rounds", 1), ("rollouts", 2), ("rollout_steps", 10), ("steps", 20))),
        ("bptt", (("iterations", 3),)),
    ],
)
def test_the_same_seed_trains_the_same_policy(kind, options, tmp_path):
    from mjlearn.experiments.run import run_experiment

    config = RunConfig(
        robot="crazyflie",
        model="lstsq",
        controller=kind,
        policy_options=options,
        seconds=0.2,
        explore_episodes=2,
        video=False,
    )
    policies = []
    for run in ("a", "b"):
        run_experiment(config, tmp_path / run)
        policies.append(load_policy(tmp_path / run / "policy.pt"))
    one, two = (p.network.state_dict() for p in policies)
    assert all(torch.equal(one[k], two[k]) for k in one)
    assert (tmp_path / "a" / "flight.npz").read_bytes() == (tmp_path / "b" / "flight.npz").read_bytes()


def test_distill_on_a_model_with_history_is_refused_up_front():
    with pytest.raises(ConfigError, match="without history"):
        RunConfig(robot="crazyflie", model="mlp", controller="distill", model_options=(("history", 2),))
    RunConfig(robot="crazyflie", model="mlp", controller="bptt", model_options=(("history", 2),))


def test_the_distilled_policy_is_labelled_by_an_mpc_of_at_least_expert_samples():
    from mjlearn.experiments.flight import labelling_config
    from mjlearn.mpc.planners import planner_config

    def labeller_samples(**changes) -> int:
        config = RunConfig(robot="ionocraft", **changes).resolve()
        robot = config.robot_spec()
        labelling = labelling_config(config, robot)
        return planner_config(labelling.planner, robot, **dict(labelling.planner_options)).samples

    assert labeller_samples(controller="mpc") == 50  # the flight's MPC: Table I's N
    assert labeller_samples(controller="distill") == 500  # DistillConfig.expert_samples
    assert labeller_samples(controller="distill", policy_options=(("expert_samples", 120),)) == 120
    assert labeller_samples(controller="distill", planner_options=(("samples", 800),)) == 800
    with pytest.raises(ConfigError, match="expert_samples"):
        labeller_samples(controller="distill", policy_options=(("expert_samples", 0),))
