"""`mjlearn export --format mbrl` (and mbrl-0.1): mbrl-lib's replay-buffer keys, shapes and values, reloaded
with numpy (tests/test_clients.py loads them in mbrl-lib itself)."""

from __future__ import annotations

import numpy as np
import pytest
from lambert_logs import crazyflie_log

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.registry import make_controller
from mjlearn.data import Dataset, DatasetMeta
from mjlearn.data.export import MBRL_01_KEYS, MBRL_KEYS
from mjlearn.robots import load_robot
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.sim.recorder import Recorder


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
    out = tmp_path / "rb" / "replay_buffer.npz"
    assert main(["export", "--format", "mbrl", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "transitions" in printed and "note:" not in printed  # named as ReplayBuffer.load reads it
    with np.load(out, allow_pickle=False) as buffer:
        assert sorted(buffer.files) == sorted(MBRL_KEYS)
        arrays = {key: buffer[key] for key in MBRL_KEYS}
    n, d = dataset.n_transitions, len(dataset.variables)
    assert arrays["obs"].shape == arrays["next_obs"].shape == (n, d)
    assert arrays["action"].shape == (n, 4) and arrays["reward"].shape == (n,)
    assert arrays["terminated"].shape == arrays["truncated"].shape == (n,)
    assert arrays["obs"].dtype == np.float32 and arrays["terminated"].dtype == bool  # as mbrl-lib stores them
    x, u, x_next = Dataset.load(path).transitions()
    # float32 rounding: half an ulp of float32 (2**-24 relative), and an absolute floor at the smallest
    # magnitudes the states reach (rates of ~1e-3 rad/s: 2**-24 * 1e-3 < 1e-10)
    np.testing.assert_allclose(arrays["obs"], x, rtol=2**-24, atol=1e-10)
    np.testing.assert_allclose(arrays["next_obs"], x_next, rtol=2**-24, atol=1e-10)
    np.testing.assert_allclose(arrays["action"], u, rtol=2**-24)
    np.testing.assert_allclose(arrays["reward"], rewards, rtol=2**-24, atol=1e-10)  # what the task gave
    ends = np.cumsum(dataset.lengths) - 1
    terminal = np.array([reason != "time_limit" for reason in reasons])
    expected = np.zeros((2, n), bool)
    expected[0, ends], expected[1, ends] = terminal, ~terminal
    np.testing.assert_array_equal(arrays["terminated"], expected[0])
    np.testing.assert_array_equal(arrays["truncated"], expected[1])  # every other episode end
    starts = ends + 1 - dataset.lengths
    np.testing.assert_array_equal(arrays["trajectory_indices"], np.stack([starts, ends + 1], axis=1))
    assert arrays["trajectory_indices"].dtype == np.int64
    episode = np.repeat(np.arange(dataset.n_episodes), dataset.lengths)
    same = episode[1:] == episode[:-1]  # within an episode, next_obs is the next row's obs
    np.testing.assert_array_equal(arrays["next_obs"][:-1][same], arrays["obs"][1:][same])

    old = tmp_path / "rb01.npz"
    assert main(["export", "--format", "mbrl-0.1", str(path), "--out", str(old)]) == 0
    assert "ReplayBuffer.load(DIR) reads DIR/replay_buffer.npz" in capsys.readouterr().out
    with np.load(old, allow_pickle=False) as buffer:
        assert sorted(buffer.files) == sorted(MBRL_01_KEYS)
        np.testing.assert_array_equal(buffer["done"], arrays["terminated"])  # 0.1's done: terminal states
        np.testing.assert_array_equal(buffer["obs"], arrays["obs"])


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
