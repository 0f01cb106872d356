"""A tracking task's reference in the recorded data: flights, collected datasets, model-based RL rounds."""

from __future__ import annotations

import numpy as np
import pytest
from rounding import EPS

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.registry import make_controller
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, DatasetError
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.robots import load_robot
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder, recorded_reference, reference_channels, simulated_meta
from mjlearn.sim.sensors import ObservationModel


@pytest.fixture(scope="module")
def crazyflie():
    return load_robot("crazyflie")


def _recorded_flight(robot, task: str, options: dict, seconds: float = 1.0):
    env = suite.load(robot.name, task, task_kwargs={"random": 5, **options})
    recorder = Recorder(simulated_meta(robot, ObservationModel.for_robot(robot), task, "position-pid"))
    controller = make_controller("position-pid", robot, target=env.task.target)
    run_episode(env, controller, [recorder], seconds=seconds)
    return env, recorder.dataset()


def _world_reference(data: Dataset, episode: int) -> np.ndarray:
    """(T + 1, H + 1, 3) the recorded reference in the world: the offsets plus the recorded positions."""
    return recorded_reference(data, episode) + data.episode(episode)[0][:, None, 0:3]


@pytest.mark.parametrize("reference", ["circle", "figure8"])
def test_a_recorded_track_flight_holds_the_tasks_reference_at_each_step(crazyflie, reference) -> None:
    """Row t holds the reference at t, t + dt, ..., t + H dt minus the robot's position at t."""
    env, data = _recorded_flight(crazyflie, "track", {"reference": reference})
    points = env.task.points + 1
    assert data.meta.channels == reference_channels(points)
    assert set(data.meta.channel_units) == {"m"}
    steps = np.arange(data.states.shape[0])[:, None] + np.arange(points)[None, :]
    expected = env.task.reference.position(crazyflie.control_dt * steps)
    magnitude = np.abs(expected).max() + np.abs(data.states[:, 0:3]).max()
    np.testing.assert_allclose(_world_reference(data, 0), expected, rtol=0, atol=8 * EPS * magnitude)


def test_a_hover_flight_records_no_reference_and_loads_as_before(crazyflie, tmp_path) -> None:
    _, data = _recorded_flight(crazyflie, "hover", {})
    assert data.meta.channels == () and recorded_reference(data, 0) is None
    loaded = Dataset.load(data.save(tmp_path / "hover.npz"))
    assert loaded.channels.shape == (data.states.shape[0], 0)


def test_collect_carries_the_reference_of_its_task_options(crazyflie, tmp_path) -> None:
    out = tmp_path / "circle.npz"
    argv = ["collect", "--robot", "crazyflie", "--task", "track", "--task-option", "reference=circle"]
    argv += ["--controller", "pid-noise", "--episodes", "2", "--steps", "20", "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    data = Dataset.load(out, "crazyflie")
    assert data.meta.task == "track" and ["reference", "circle"] in data.meta.collect_config["task_options"]
    circle = suite.load("crazyflie", "track", task_kwargs={"reference": "circle"}).task.reference
    for episode in range(data.n_episodes):
        now = _world_reference(data, episode)[:, 0]
        times = crazyflie.control_dt * np.arange(len(now))
        np.testing.assert_allclose(now, circle.position(times), rtol=0, atol=8 * EPS * 2.0)


def test_collect_refuses_a_bad_task_option_and_the_fast_path_on_a_task_that_acts_each_step(
    crazyflie, tmp_path, capsys
) -> None:
    out = tmp_path / "never.npz"
    base = ["collect", "--robot", "crazyflie", "--episodes", "1", "--steps", "5", "--out", str(out)]
    assert main([*base, "--task", "track", "--task-option", "size=9"]) == 2
    assert "beyond 0.9 of the flight box" in capsys.readouterr().err
    assert main([*base, "--task", "hover", "--task-option", "wind=2"]) == 2
    assert "takes no such option" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="leave out --fast"):
        CollectConfig(robot="crazyflie", task="disturb", fast=True)
    assert not out.exists()


def test_a_tracking_flight_joins_hover_data_without_its_reference(crazyflie) -> None:
    """What a model-based RL round on the task does: the flight's reference channels are dropped to
    join exploration data recorded on hover (which have none); a channel not held is refused."""
    hover, _ = collect(CollectConfig(robot="crazyflie", controller="random", episodes=2, steps=10))
    _, flight = _recorded_flight(crazyflie, "track", {"reference": "circle"}, seconds=0.2)
    with pytest.raises(DatasetError, match="different channels"):
        hover.concatenate(flight)
    joined = hover.concatenate(flight.with_channels(hover.meta.channels))
    assert joined.n_episodes == 3 and joined.channels.shape == (joined.states.shape[0], 0)
    assert np.array_equal(joined.episode(2)[0], flight.episode(0)[0])
    first = reference_channels(1)
    kept = flight.with_channels(first)
    assert kept.meta.channels == first and np.array_equal(kept.channels, flight.channels[:, :3])
    with pytest.raises(DatasetError, match="holds no channels"):
        hover.with_channels(first)
