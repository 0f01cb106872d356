"""`mjlearn export --format mbrl`: mbrl-lib's replay-buffer keys, shapes and values, reloaded with numpy."""

from __future__ import annotations

import numpy as np
import pytest
from lambert_logs import crazyflie_log

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.registry import make_controller
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.data.export import MBRL_KEYS
from mjlearn.loop import BaseCallback, run_episode
from mjlearn.recorder import Recorder
from mjlearn.robots import load_robot


class Rewards(BaseCallback):
    """The rewards the task handed out, as the loop saw them."""

    def __init__(self):
        self.rewards = []

    def after_control_step(self, transition) -> None:
        self.rewards.append(transition.reward)


def flights(tmp_path):
    """Crazyflie episodes, held by a noisy PID or ended by the task (random thrusts tip it over), with
    the rewards the task gave."""
    robot = load_robot("crazyflie")
    recorder = Recorder(DatasetMeta(robot="crazyflie", task="hover", control_dt=robot.control_dt))
    rewards = Rewards()
    env = suite.load("crazyflie", "hover", task_kwargs={"random": 1})
    for seed, name in enumerate(("pid-noise", "random", "pid-noise", "random")):
        controller = make_controller(name, robot, sigma=0.03 if name == "random" else None, seed=seed)
        run_episode(env, controller, [recorder, rewards], seconds=60 * robot.control_dt)
    dataset = recorder.dataset()
    path = dataset.save(tmp_path / "data.npz")
    return dataset, path, np.array(rewards.rewards)


def test_export_mbrl_writes_the_replay_buffer_keys_with_the_datasets_values(tmp_path, capsys):
    dataset, path, rewards = flights(tmp_path)
    reasons = dataset.meta.end_reasons
    assert "time_limit" in reasons and set(reasons) - {"time_limit"}  # both kinds of episode end
    out = tmp_path / "replay_buffer.npz"
    assert main(["export", "--format", "mbrl", str(path), "--out", str(out)]) == 0
    assert "transitions" in capsys.readouterr().out
    with np.load(out, allow_pickle=False) as buffer:
        assert sorted(buffer.files) == sorted(MBRL_KEYS)
        arrays = {key: buffer[key] for key in MBRL_KEYS}
    n, d = dataset.n_transitions, len(dataset.variables)
    assert arrays["obs"].shape == arrays["next_obs"].shape == (n, d)
    assert arrays["action"].shape == (n, 4) and arrays["reward"].shape == arrays["done"].shape == (n,)
    assert arrays["obs"].dtype == np.float32 and arrays["done"].dtype == bool  # as mbrl-lib stores them
    x, u, x_next = Dataset.load(path).transitions()
    np.testing.assert_allclose(arrays["obs"], x, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(arrays["next_obs"], x_next, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(arrays["action"], u, rtol=1e-6)
    np.testing.assert_allclose(arrays["reward"], rewards, rtol=1e-6, atol=1e-7)  # what the task gave
    ends = np.cumsum(dataset.lengths) - 1
    expected = np.zeros(n, bool)
    expected[ends] = [reason != "time_limit" for reason in reasons]
    np.testing.assert_array_equal(arrays["done"], expected)
    episode = np.repeat(np.arange(dataset.n_episodes), dataset.lengths)
    same = episode[1:] == episode[:-1]  # within an episode, next_obs is the next row's obs
    np.testing.assert_array_equal(arrays["next_obs"][:-1][same], arrays["obs"][1:][same])


def test_export_refuses_bad_input_in_one_line(tmp_path, capsys):
    _, path, _ = flights(tmp_path)
    assert main(["export", "--format", "mbrl", str(path), "--out", str(tmp_path / "rb.txt")]) == 2
    assert ".npz" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["export", "--format", "d4rl", str(path), "--out", str(tmp_path / "rb.npz")])
    assert exited.value.code == 2 and "invalid choice: 'd4rl'" in capsys.readouterr().err
    assert main(["export", "--format", "mbrl", str(tmp_path / "nope.npz"), "--out", "x.npz"]) == 3
    assert "does not exist" in capsys.readouterr().err
    out = str(tmp_path / "rb.npz")
    for robot, code, gist in (
        ("ionocraft", 3, "the dataset was made for robot 'crazyflie', not 'ionocraft'"),  # rewards of another
        ("crazyfly", 2, "unknown robot 'crazyfly'"),  # the flag's typo, not the dataset's fault
    ):
        assert main(["export", "--format", "mbrl", str(path), "--robot", robot, "--out", out]) == code
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and gist in err, err
    assert not (tmp_path / "rb.npz").exists()


def test_a_log_without_ground_truth_states_is_not_exported_with_rewards(tmp_path, capsys):
    log = crazyflie_log(tmp_path / "cf.csv", flights=3, steps=8, seed=0)
    imported = tmp_path / "real.npz"
    assert (
        main(["import", "--format", "lambert-sas", str(log), "--robot", "crazyflie", "--out", str(imported)])
        == 0
    )
    capsys.readouterr()
    assert main(["export", "--format", "mbrl", str(imported), "--out", str(tmp_path / "rb.npz")]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds no ground-truth states" in err, err


@pytest.mark.parametrize("robot", ["x2"])
def test_a_dataset_of_an_unshipped_robot_asks_for_its_mjcf(tmp_path, capsys, robot):
    dataset, _, _ = flights(tmp_path)
    foreign = Dataset(
        dataset.states,
        dataset.observations,
        dataset.actions,
        dataset.lengths,
        dataset.meta.replace(robot=robot),
    )
    path = foreign.save(tmp_path / "x2.npz")
    assert main(["export", "--format", "mbrl", str(path), "--out", str(tmp_path / "rb.npz")]) == 3
    assert "--robot PATH.xml" in capsys.readouterr().err
