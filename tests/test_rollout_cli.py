"""`mjlearn rollout` and `mjlearn robots` end to end: summaries, videos, and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import mediapy
import pytest
import scaled_quad
from processes import DEADLINE_S

from mjlearn.cli import main


def test_pid_hover_rollout_writes_the_video(tmp_path, capsys) -> None:
    out = tmp_path / "videos" / "hover.mp4"
    argv = ["rollout", "--robot", "crazyflie", "--task", "hover", "--controller", "pid", "--seconds", "1"]
    argv += ["--seed", "2", "--video", str(out), "--camera", "overview", "--fps", "20"]
    argv += ["--width", "96", "--height", "64"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "flew 1.000 s of 1.000 s, ended by time_limit" in printed
    assert "altitude error RMS" in printed and "tilt RMS" in printed
    assert mediapy.read_video(str(out)).shape == (21, 64, 96, 3)


def test_rollout_of_a_robot_given_by_path(tmp_path, capsys) -> None:
    path = scaled_quad.write_quad(tmp_path)
    assert main(["rollout", "--robot", str(path), "--seconds", "0.5"]) == 0
    assert "bigquad hover with pid (seed 0): flew 0.500 s" in capsys.readouterr().out


def test_exploration_controllers_are_accepted(capsys) -> None:
    assert main(["rollout", "--robot", "ionocraft", "--controller", "random", "--seconds", "0.05"]) == 0
    assert "ionocraft hover with random" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rollout", "--robot", "crazyfly"], "unknown robot 'crazyfly'"),
        (["rollout", "--task", "hovr"], "did you mean 'hover'"),
        (["rollout", "--controller", "lqg"], "unknown controller 'lqg'"),
        (["rollout", "--seconds", "-1"], "--seconds must be a finite number > 0"),
        (["rollout", "--seconds", "0.1", "--video", "x.mp4", "--camera", "side"], "no camera 'side'"),
        (["robots", "missing/robot.xml"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(
    argv: list[str], message: str, capsys, tmp_path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_robots_lists_derived_numbers() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mjlearn", "robots"],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        check=True,
    ).stdout
    assert "crazyflie: mass 27 g, hover thrust 66.2175 mN per actuator" in out
    assert "ionocraft: mass 0.067 g, hover thrust 0.164317 mN per actuator" in out
    assert "yaw authority: no (no yaw torque)" in out
    assert "tau_z     -0.0251    0.0251   -0.0251    0.0251" in out
