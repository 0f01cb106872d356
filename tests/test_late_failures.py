"""A late step never costs earlier results: whatever happens to the video or a plot, metrics.json is
written, with the failure recorded in it, and the run says so in one line (exit 4)."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from processes import DEADLINE_S

from mjlearn.cli import main
from mjlearn.core.fileio import is_partial
from mjlearn.data import Dataset
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.run import run_experiment

BROKEN_FFMPEG = """#!/bin/sh
echo "ffmpeg: this one is broken" >&2
exit 1
"""


@pytest.fixture
def broken_ffmpeg(tmp_path) -> Path:
    """A folder whose `ffmpeg` starts, then fails (as a broken build or a crash does)."""
    folder = tmp_path / "bin"
    folder.mkdir()
    (folder / "ffmpeg").write_text(BROKEN_FFMPEG)
    (folder / "ffmpeg").chmod(0o755)
    return folder


def test_mjlearn_run_with_a_broken_ffmpeg_still_writes_every_result(tmp_path, broken_ffmpeg):
    out = tmp_path / "run"
    (out).mkdir()
    (out / "metrics.json").write_text('{"from": "an earlier run"}')  # must not survive as this run's
    env = {**os.environ, "PATH": f"{broken_ffmpeg}{os.pathsep}{os.environ['PATH']}"}
    argv = [sys.executable, "-m", "mjlearn", "run", "--robot", "crazyflie", "--model", "lstsq"]
    done = subprocess.run(
        [*argv, "--seconds", "0.4", "--explore-episodes", "3", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        env=env,
    )
    assert done.returncode == 4, done.stderr
    assert done.stdout.startswith(("SUCCESS", "FAILED"))  # the summary of what flew
    errors = [line for line in done.stderr.splitlines() if line.startswith("mjlearn run: error:")]
    assert len(errors) == 1 and "flight.mp4" in errors[0] and "Traceback" not in done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert "ffmpeg: this one is broken" in metrics["failed_outputs"]["flight.mp4"]
    assert set(metrics["failed_outputs"]) == {"flight.mp4"}
    assert metrics["seconds_aloft"] > 0 and "from" not in metrics
    names = set(os.listdir(out))
    assert names == {
        "config.json",
        "data.npz",
        "model.pt",
        "flight.npz",
        "flight.png",
        "prediction.png",
        "metrics.json",
    }
    assert Dataset.load(out / "flight.npz").n_episodes == metrics["eval_episodes"]  # every evaluation flight
    assert not [n for n in names if is_partial(n)]


def test_a_plot_that_fails_is_recorded_and_the_rest_is_written(tmp_path, monkeypatch):
    import mjlearn.evaluation.flight_plots as flight_plots

    def disk_full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(flight_plots, "plot_flight", disk_full)
    config = RunConfig(robot="crazyflie", model="lstsq", seconds=0.2, explore_episodes=2, video=False)
    metrics = run_experiment(config, tmp_path)
    assert "No space left on device" in metrics["failed_outputs"]["flight.png"]
    assert json.loads((tmp_path / "metrics.json").read_text())["failed_outputs"] == metrics["failed_outputs"]
    assert (tmp_path / "prediction.png").stat().st_size > 0 and not (tmp_path / "flight.png").exists()


def test_rollout_with_a_broken_ffmpeg_prints_its_flight_then_one_line(
    capsys, tmp_path, broken_ffmpeg, monkeypatch
):
    monkeypatch.setenv("PATH", f"{broken_ffmpeg}{os.pathsep}{os.environ['PATH']}")
    video = tmp_path / "flight.mp4"
    code = main(["rollout", "--robot", "crazyflie", "--seconds", "0.2", "--video", str(video)])
    captured = capsys.readouterr()
    assert code == 4
    assert "crazyflie hover with pid" in captured.out  # what flew is reported
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "ffmpeg could not write" in lines[0] and "this one is broken" in lines[0]
    assert os.listdir(tmp_path) == ["bin"]  # no video, no partial file
