"""`mjlearn collect` end to end: output file, summary, errors, Ctrl-C and SIGKILL."""

import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from processes import DEADLINE_S

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import CollectConfig, collect


def test_collect_writes_a_dataset_and_a_summary(tmp_path, capsys):
    out = tmp_path / "data.npz"
    argv = ["collect", "--robot", "crazyflie", "--controller", "uniform", "--episodes", "3", "--steps", "10"]
    rc = main([*argv, "--obs", "imu", "--noise", "0.01", "--rate", "25", "--seed", "2", "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    data = Dataset.load(out, robot="crazyflie")
    assert data.n_episodes == 3 and data.variables[0] == "ax"
    assert f"transitions: {data.n_transitions}" in printed and "episodes ended early" in printed
    meta = data.meta
    assert meta.controller == "uniform" and meta.seed == 2 and meta.observation["rate_hz"] == 25.0
    assert meta.physics_dt == 0.002 and meta.control_dt == 0.02 and meta.mjlearn_version
    early = [r for r in meta.end_reasons if r != "time_limit"]
    assert f"episodes ended early: {len(early)}" in printed


def test_fast_flag_gives_the_same_dataset(tmp_path):
    argv = [
        "collect",
        "--robot",
        "ionocraft",
        "--episodes",
        "4",
        "--steps",
        "20",
        "--seed",
        "5",
        "--no-progress",
    ]
    assert main([*argv, "--out", str(tmp_path / "loop.npz")]) == 0
    assert main([*argv, "--fast", "--out", str(tmp_path / "fast.npz")]) == 0
    loop, fast = Dataset.load(tmp_path / "loop.npz"), Dataset.load(tmp_path / "fast.npz")
    for name in ("states", "observations", "actions", "lengths"):
        assert np.array_equal(getattr(loop, name), getattr(fast, name))
    assert loop.meta.collect_config["fast"] is False and fast.meta.collect_config["fast"] is True
    assert loop.meta.replace(collect_config={}) == fast.meta.replace(collect_config={})


def test_table_one_defaults():
    config = CollectConfig()
    assert (config.robot, config.controller, config.episodes, config.steps) == (
        "ionocraft",
        "random",
        250,
        100,
    )
    data, summary = collect(CollectConfig(episodes=2, steps=3))
    assert data.meta.controller_config["sigma"] == pytest.approx(25e-6)
    assert data.meta.physics_dt == pytest.approx(1e-4) and data.meta.control_dt == pytest.approx(1e-3)
    assert summary.transitions == 6 and summary.seconds == pytest.approx(0.006)


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--episodes", "0"], "episodes must be"),
        (["--steps", "-3"], "steps must be"),
        (["--sigma", "-1"], "sigma must be"),
        (["--noise", "-0.1"], "noise"),
        (["--noise", "abc"], "--noise expects"),
        (["--obs", "x,velocity"], "unknown observation variable"),
        (["--robot", "blimp"], "unknown robot"),
        (["--controller", "pid-noise", "--fast"], "open-loop"),
    ],
)
def test_bad_input_is_one_line_and_non_zero(tmp_path, capsys, flags, message):
    out = tmp_path / "data.npz"
    assert main(["collect", *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjlearn collect: error:") and message in err and "\n" not in err
    assert not out.exists()


def test_config_validation():
    with pytest.raises(ConfigError):
        CollectConfig(episodes=0)
    with pytest.raises(ConfigError):
        CollectConfig(rate_hz=-5.0)
    with pytest.raises(ConfigError):
        CollectConfig(seed=-1)


class Collecting:
    """`mjlearn collect` in a subprocess, with its progress bar watched until episodes are done."""

    def __init__(self, out, episodes=20000):
        command = [
            sys.executable,
            "-m",
            "mjlearn",
            "collect",
            "--robot",
            "crazyflie",
            "--episodes",
            str(episodes),
        ]
        self.process = subprocess.Popen(
            [*command, "--steps", "50", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        self.stderr, self.episodes = b"", episodes
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        while chunk := self.process.stderr.read1(4096):
            self.stderr += chunk

    def wait_for_episodes(self, n, timeout=DEADLINE_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            done = [
                int(n) for n in re.findall(rb"(\d+)/%d " % self.episodes, self.stderr)
            ]  # tqdm's "n/total"
            if done and done[-1] >= n:
                return
            assert self.process.poll() is None, self.stderr.decode()
            time.sleep(0.05)
        raise AssertionError(f"no progress after {timeout} s: {self.stderr.decode()!r}")


def test_ctrl_c_saves_the_finished_episodes(tmp_path):
    out = tmp_path / "data.npz"
    run = Collecting(out)
    run.wait_for_episodes(3)
    run.process.send_signal(signal.SIGINT)
    stdout, _ = run.process.communicate(timeout=DEADLINE_S)
    assert run.process.returncode == 130
    data = Dataset.load(out)
    assert 3 <= data.n_episodes < run.episodes
    assert f"episodes: {data.n_episodes} of {run.episodes} (interrupted)" in stdout.decode()
    assert f"({data.n_episodes} of {run.episodes} episodes, marked interrupted)" in stdout.decode()
    assert data.meta.interrupted and data.meta.collect_config["episodes"] == run.episodes
    assert data.meta.collect_report == {
        "episodes_requested": run.episodes,
        "episodes_gathered": data.n_episodes,
        "episodes_dropped": 0,
        "stopped_by": "interrupted",
    }
    assert np.all(data.lengths > 0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.npz"]


def test_sigkill_leaves_the_previous_output_intact(tmp_path):
    out = tmp_path / "data.npz"
    collect(CollectConfig(robot="crazyflie", episodes=1, steps=2))[0].save(out)
    previous = out.read_bytes()
    run = Collecting(out)
    run.wait_for_episodes(2)
    os.kill(run.process.pid, signal.SIGKILL)
    run.process.communicate(timeout=DEADLINE_S)
    assert run.process.returncode == -signal.SIGKILL
    assert out.read_bytes() == previous
    assert Dataset.load(out).n_episodes == 1
