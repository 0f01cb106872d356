"""Budgets before work: every size a user sets is refused in one line (exit 2) before any exploration,
fit or collection when it is out of range or its memory exceeds the machine's; allocation failures the
estimates did not foresee exit 4 in one line; a collection stopped by memory keeps what it flew."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mjlearn.cli import _report, main
from mjlearn.core.budgets import SIZE_LIMITS, available_memory, check_memory
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import STOPPED_BY_MEMORY, CollectConfig, _recorded, collect
from mjlearn.models import MODELS, config_from_dict
from mjlearn.sim.loop import EpisodeRecord
from mjlearn.sim.recorder import Recorder

HUGE = "1000000000"
# in range, but no machine holds them: 1024 members of 64 layers of 65536 units (~5 PiB to train)
ENSEMBLE_BEYOND_MEMORY = ("members=1024", "layers=64", "hidden=65536")


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    data = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=10))[0]
    return data.save(tmp_path_factory.mktemp("data") / "data.npz")


def _options(flag: str, values) -> list[str]:
    return [word for value in values for word in (flag, value)]


@pytest.mark.parametrize(
    "argv, gist",
    [
        (
            ["run", "--robot", "crazyflie", "--model", "lstsq", "--controller", "distill"]
            + ["--policy-option", f"hidden={HUGE}"],
            f"policy hidden = {HUGE} is out of range: at most 65,536 units per hidden layer",
        ),
        (["run", "--model-option", f"hidden={HUGE}"], f"model hidden = {HUGE} is out of range"),
        (
            ["run", "--model", "ensemble", *_options("--model-option", ENSEMBLE_BEYOND_MEMORY)],
            "65536 x 64 x 1024 needs about",
        ),
        (
            ["run", "--explore-episodes", "10000000", "--explore-steps", "100000000"],
            "explore_episodes x explore_steps",
        ),
        (["run", "--robot", "crazyflie", "--seconds", "1e9"], "for the flights' records"),
        (["run", "--planner-option", "horizon=1000000"], "planner horizon = 1000000 is out of range"),
        (
            ["run", "--robot", "crazyflie", "--model", "lstsq", "--controller", "bptt"]
            + ["--policy-option", "batch_size=10000000", "--policy-option", "horizon=100000"],
            "policy hidden x layers = 64 x 2, bptt batch_size x horizon = 10000000 x 100000 needs about",
        ),
        (
            ["collect", "--episodes", "1000000000000"],
            "episodes = 1000000000000 is out of range: at most 10,000,000",
        ),
        (
            ["collect", "--episodes", "10000000", "--steps", "10000"],
            "episodes x steps = 10000000 x 10000 needs about",
        ),
        (["collect", "--steps", "1000000000"], "steps = 1000000000 is out of range"),
        (["rollout", "--seconds", "1e9"], "seconds = 1e+09 needs about"),
        (["run", "--seconds", "1e308"], "seconds = 1e+308 is out of range"),  # inf steps: no count
        (["rollout", "--seconds", "1e300"], "seconds = 1e+300 is out of range"),
        (
            ["rollout", "--seconds", "1e5", "--video", "VIDEO"],
            "seconds x fps x width x height = 100000 x 30 x",
        ),
    ],
)
def test_sizes_are_refused_before_any_work(capsys, tmp_path, argv, gist):
    out = ["--out", str(tmp_path / "out")] if argv[0] != "rollout" else []
    code = main([*(str(tmp_path / "v.mp4") if a == "VIDEO" else a for a in argv), *out])
    line = one_line(capsys.readouterr().err)
    assert code == 2 and gist in line, line
    assert not any(tmp_path.iterdir())  # nothing explored, fitted or collected, nothing written


@pytest.mark.parametrize(
    "options, gist",
    [
        (["--hidden", HUGE], f"model hidden = {HUGE} is out of range"),
        (["--model-option", "layers=1000"], "model layers = 1000 is out of range: at most 64 hidden layers"),
        (["--model-option", "history=100000"], "model history = 100000 is out of range"),
    ],
)
def test_train_refuses_sizes_before_the_fit(capsys, tmp_path, tiny_dataset, options, gist):
    out = tmp_path / "m"
    code = main(["train", "--data", str(tiny_dataset), "--model", "mlp", *options, "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 2 and gist in line and not out.exists(), line


def test_train_refuses_a_fit_beyond_memory_naming_the_fields(capsys, tmp_path, tiny_dataset):
    out = tmp_path / "m"
    options = _options("--model-option", ENSEMBLE_BEYOND_MEMORY)
    code = main(["train", "--data", str(tiny_dataset), "--model", "ensemble", *options, "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 2 and not out.exists()
    assert re.search(
        r"model hidden x layers x members = 65536 x 64 x 1024 needs about [\d.]+ PiB of memory", line
    )
    assert "available on this machine: ask for less" in line


def test_every_limit_is_reachable_and_guarded():
    """Each limit is one more than a value accepted, as the configs check them (a bool is no count)."""
    mlp = MODELS["mlp"]
    assert config_from_dict(mlp, {"hidden": SIZE_LIMITS["hidden"][0]}).hidden == 65_536
    for value in (SIZE_LIMITS["hidden"][0] + 1, True, 2.0):
        with pytest.raises(ConfigError, match="model hidden"):
            config_from_dict(mlp, {"hidden": value})
    # the estimate is what the network holds: 4 bytes x (5 copies of its parameters + a batch's activations)
    (need,) = config_from_dict(mlp, {"hidden": 100, "layers": 2, "batch_size": 256}).memory_needs(12)
    weights = (19 + 1) * 100 + (100 + 1) * 100 + (100 + 1) * 12  # in: 12 variables, 3 angles twice, 4 actions
    assert need.bytes == 4 * (5 * weights + 256 * 100 * 2 * 3)
    check_memory([need])  # the paper's network fits any machine


def _call():
    return argparse.Namespace(command="train", debug=False)


@pytest.mark.parametrize(
    "allocate, gist",
    [
        (lambda: torch.empty(2**50, dtype=torch.uint8), r"out of memory \(1 PiB at once\)"),
        (lambda: np.empty(2**50, dtype=np.uint8), r"out of memory \(1.00 PiB at once\)"),
    ],
)
def test_allocation_failures_exit_4_in_one_line(capsys, allocate, gist):
    assert _report(_call(), allocate) == 4
    line = one_line(capsys.readouterr().err)
    assert re.search(gist, line) and line.endswith(
        "ask for less (episodes, samples, model size) or free memory"
    )


def test_a_bug_is_still_a_bug(capsys):
    assert _report(_call(), lambda: 1 / 0) == 70
    assert "internal error (a bug in mjlearn" in capsys.readouterr().err


def test_memory_running_out_while_assembling_the_dataset_keeps_what_fits():
    """A real allocation failure: an episode whose arrays are views of 10^12 rows (no memory held)
    cannot be concatenated; the newest half is dropped until the rest fits, and the report says so."""
    data = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=10))[0]
    recorder = Recorder(data.meta)
    record = EpisodeRecord(
        steps=10, seconds=0.2, end_reason="time_limit", clipped_actions=0, total_reward=0.0
    )
    for i in range(3):
        recorder.add_episode(*data.episode(i), record)
    rows = 10**12
    huge = [np.broadcast_to(np.zeros(n), (rows + (n != 4), n)) for n in (12, len(data.variables), 4)]
    recorder.add_episode(*huge, record)
    dataset, stopped_by, dropped = _recorded(recorder, None, requested=4)
    assert (dataset.n_episodes, stopped_by, dropped) == (2, STOPPED_BY_MEMORY, 2)
    np.testing.assert_array_equal(dataset.states, data.select([0, 1]).states)
    assert dataset.meta.interrupted
    assert dataset.meta.collect_report == {
        "episodes_requested": 4,
        "episodes_gathered": 2,
        "episodes_dropped": 2,
        "stopped_by": STOPPED_BY_MEMORY,
    }


LIMITED = """
import re, resource, sys
from pathlib import Path
from mjlearn.cli import main
out, margin = sys.argv[1], int(sys.argv[2]) << 20
base = ["collect", "--robot", "crazyflie", "--controller", "pid-noise", "--no-progress"]
assert main([*base, "--episodes", "2", "--out", out + ".warm.npz"]) == 0  # everything loaded once
size = int(re.search(r"VmSize:\\s+(\\d+) kB", Path("/proc/self/status").read_text())[1]) << 10
resource.setrlimit(resource.RLIMIT_AS, (size + margin, resource.RLIM_INFINITY))  # ulimit -v
sys.exit(main([*base, "--episodes", "20000", "--out", out]))
"""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="an address-space limit, read from /proc")
def test_collect_out_of_memory_writes_the_finished_episodes(tmp_path):
    """Under `ulimit -v`, memory runs out as a MemoryError (not the kernel's OOM kill): the episodes
    flown so far are written, marked interrupted, and the command says so in one line (exit 4).
    The 20000 episodes pass the budget (it reads the machine's memory, not the process's limit)."""
    if (available_memory() or 0) < 2 << 30:
        pytest.skip("the budget of 20000 episodes needs 2 GiB available")
    out = tmp_path / "data.npz"
    child = subprocess.run(
        [sys.executable, "-c", LIMITED, str(out), "32"], capture_output=True, text=True, timeout=900
    )
    line = one_line(child.stderr)
    assert child.returncode == 4, child.stderr
    match = re.fullmatch(
        rf"mjlearn collect: error: out of memory after (\d+) of 20000 episodes: {re.escape(str(out))} "
        r"holds the \1 finished",
        line,
    )
    assert match, line
    data = Dataset.load(out)
    assert data.n_episodes == int(match[1]) >= 1 and data.meta.interrupted
    assert data.meta.collect_report["stopped_by"] == STOPPED_BY_MEMORY
    assert data.meta.collect_report["episodes_requested"] == data.meta.collect_config["episodes"] == 20000
    assert f"episodes: {data.n_episodes} of 20000 (out of memory)" in child.stdout
