"""The run's protocol: its evaluation flights are held out by construction (initial states and sensor
streams no training episode used), they never enter the data, K of them decide the run, and a
realistic variant is one airframe flown in every episode."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import airframe
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import Flight
from mjlearn.experiments.run import evaluation_metrics, run_experiment
from mjlearn.experiments.seeds import RunSeeds, run_seeds
from mjlearn.models import load_model, make_model
from mjlearn.robots import load_robot

# the Ionocraft with least squares, a few short episodes: each run takes seconds
SMALL = dict(robot="ionocraft", model="lstsq", explore_episodes=4, seconds=0.1, video=False, sim_threads=1)


def _starts(data: Dataset) -> np.ndarray:
    """(E, 12) each episode's true initial state."""
    return np.stack([data.episode(i)[0][0] for i in range(data.n_episodes)])


def _task_start(robot: str, task_seed: int) -> np.ndarray:
    """The true initial state of the hover task's episode seeded with `task_seed`."""
    env = suite.load(robot, "hover")
    env.task.seed(task_seed)
    return env.reset().observation["state"]


@pytest.mark.parametrize("iterations", [0, 2])
def test_no_evaluation_start_occurs_among_the_training_episodes_starts(tmp_path, iterations):
    metrics = run_experiment(RunConfig(**SMALL, iterations=iterations, eval_episodes=3), tmp_path)
    trained, flown = Dataset.load(tmp_path / "data.npz"), Dataset.load(tmp_path / "flight.npz")
    assert trained.n_episodes == 4 + iterations and flown.n_episodes == 3  # rounds fly their own starts
    training, evaluation = _starts(trained), _starts(flown)
    for start in evaluation:
        assert not np.any(np.all(training == start, axis=1)), start
    assert len({row.tobytes() for row in training}) == len(training)  # every round a new start
    # the recorded seeds are the ones flown: each episode starts where its task seed puts it
    assert len(metrics["train_episode_seeds"]) == trained.n_episodes
    for seeds, start in zip(metrics["train_episode_seeds"] + metrics["eval_seeds"], [*training, *evaluation]):
        np.testing.assert_array_equal(_task_start("ionocraft", seeds[0]), start)
    used = {s for seeds in metrics["train_episode_seeds"] for s in seeds}
    assert not used.intersection(s for seeds in metrics["eval_seeds"] for s in seeds)  # sensor seeds too
    assert [r["round"] for r in metrics["rounds"]] == list(range(iterations))
    assert metrics["data_transitions"] == trained.n_transitions


def test_data_npz_holds_what_the_final_model_was_trained_on_and_no_evaluation(tmp_path):
    config = RunConfig(**SMALL, iterations=1, eval_episodes=2)
    run_experiment(config, tmp_path)
    data = Dataset.load(tmp_path / "data.npz")
    train, validation = data.split((0.85, 0.15), seed=config.seed)  # the run's own split
    refit = make_model("lstsq", robot="ionocraft", variables=data.variables)
    refit.fit(train, validation)
    saved = load_model(tmp_path / "model.pt")
    x, u, _ = data.transitions()
    with torch.inference_mode():
        np.testing.assert_array_equal(
            saved.predict(torch.from_numpy(x), torch.from_numpy(u)).numpy(),
            refit.predict(torch.from_numpy(x), torch.from_numpy(u)).numpy(),
        )
    flown = Dataset.load(tmp_path / "flight.npz")
    for start in _starts(flown):  # no evaluation transition entered the data
        assert not np.any(np.all(data.states == start, axis=1))


def test_a_realistic_variant_is_one_airframe_and_its_evaluation_reads_new_sensor_noise(tmp_path):
    """crazyflie_real: every episode (exploration, rounds, evaluation) flies the robot seed's physics
    draw; the evaluation flights' sensor noise is none of the training episodes'."""
    config = RunConfig(
        robot="crazyflie_real",
        model="lstsq",
        explore_episodes=3,
        explore_steps=10,
        seconds=0.2,
        iterations=1,
        eval_episodes=2,
        video=False,
        planner_options=(("samples", 64),),
    )
    metrics = run_experiment(config, tmp_path / "a")
    trained, flown = (Dataset.load(tmp_path / "a" / name) for name in ("data.npz", "flight.npz"))
    robot = load_robot("crazyflie_real")
    draw = airframe(robot, 0).to_json()
    assert metrics["robot_seed"] == 0
    assert list(trained.meta.physics_draws) == [draw] * 4 and list(flown.meta.physics_draws) == [draw] * 2

    def first_noise(data: Dataset) -> list[np.ndarray]:
        return [data.episode(i)[1][0] - data.episode(i)[0][0] for i in range(data.n_episodes)]

    training = first_noise(trained)
    assert all(np.any(noise != 0) for noise in training)  # motion capture is noisy
    for noise in first_noise(flown):
        assert not any(np.allclose(noise, seen) for seen in training)
    other = run_experiment(
        dataclasses.replace(config, robot_seed=7, iterations=0, eval_episodes=1), tmp_path / "b"
    )
    assert other["robot_seed"] == 7 and other["seed"] == 0  # the same seed, another airframe
    assert Dataset.load(tmp_path / "b" / "flight.npz").meta.physics_draws == (airframe(robot, 7).to_json(),)
    assert airframe(robot, 7) != airframe(robot, 0) and airframe(load_robot("crazyflie"), 7) == airframe(
        load_robot("crazyflie"), 0
    )  # an ideal robot has one physics


def _flight(success: bool, pos_rms_m: float, seeds=(1, 2, 3)) -> Flight:
    return Flight(dataset=None, metrics={"success": success, "pos_rms_m": pos_rms_m}, frames=[], seeds=seeds)


def test_the_run_succeeds_only_when_every_evaluation_flight_does():
    seeds = run_seeds(0, 2, 0, 3)
    mixed = evaluation_metrics([_flight(True, 0.02), _flight(False, 0.001), _flight(True, 0.04)], seeds)
    assert not mixed["success"] and mixed["eval_successes"] == 2 and mixed["eval_episodes"] == 3
    assert mixed["success_rate"] == pytest.approx(2 / 3)
    # over the flights that held: a tipped flight's RMS covers only the time it flew
    assert mixed["pos_rms_median_m"] == pytest.approx(0.03) and mixed["pos_rms_worst_m"] == 0.04
    held = evaluation_metrics([_flight(True, 0.02)] * 3, seeds)
    assert held["success"] and held["success_rate"] == 1.0
    failed = evaluation_metrics([_flight(False, 0.01)] * 3, seeds)
    assert failed["pos_rms_median_m"] is None and failed["pos_rms_worst_m"] is None


def test_seed_streams_are_disjoint_and_each_episode_keeps_its_seeds_whatever_the_counts():
    small, large = run_seeds(3, 5, 2, 3), run_seeds(3, 50, 8, 20)
    assert large.exploration[:5] == small.exploration and large.evaluation[:3] == small.evaluation
    assert large.training[:2] == small.training  # more rounds or flights add episodes, change none
    everything = [s for seeds in (*large.trained_on, *large.evaluation) for s in seeds]
    assert len(set(everything)) == len(everything)
    assert run_seeds(4, 5, 2, 3).evaluation != small.evaluation
    with pytest.raises(ConfigError, match="shares a seed"):
        RunSeeds(small.exploration, small.training, small.exploration[:1])
    with pytest.raises(ConfigError, match="at least one evaluation"):
        RunSeeds(small.exploration, small.training, ())


def test_eval_episodes_flag_file_key_summary_and_bad_values(tmp_path, capsys):
    out = tmp_path / "run"
    toml = tmp_path / "run.toml"
    toml.write_text('eval-episodes = 2\nrobot-seed = 5\nmodel = "lstsq"\n')
    argv = ["run", "--config", str(toml), "--explore-episodes", "3", "--seconds", "0.1", "--no-video"]
    assert main([*argv, "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["eval_episodes"] == 2 and printed["robot_seed"] == 5
    assert main([*argv, "--eval-episodes", "4", "--sim-threads", "1", "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert summary.startswith("SUCCESS: ionocraft hover with random MPC on lstsq: 4 of 4 held-out flights")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["eval_episodes"] == 4 and len(metrics["eval_flights"]) == 4
    # the existing keys are the first evaluation flight's, the plots' and the video's
    assert metrics["pos_rms_m"] == metrics["eval_flights"][0]["pos_rms_m"]
    assert RunConfig().eval_episodes >= 3
    for bad, message in (("0", "eval_episodes must be a whole number >= 1"), ("-2", ">= 1")):
        assert main(["run", "--eval-episodes", bad, "--out", str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err
    assert main(["run", "--model", "oracle", "--iterations", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "the oracle learns nothing" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
