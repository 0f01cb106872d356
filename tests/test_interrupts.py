"""Ctrl-C at any moment of any verb, imports included: exit 130, one line, finished outputs intact.

Each test waits for a moment (a library being loaded, a stage's line on stderr), then interrupts a
process that is certainly still running (stopped while signalled, see tests/processes.py), with work
that cannot finish before the test interrupts it (twenty thousand episodes, a 10000 s flight), within
any machine's memory budget (mjlearn.core.budgets).
"""

from __future__ import annotations

import os
import re

import pytest
from processes import Child, mjlearn_argv, stderr_lines

from mjlearn.core.fileio import is_partial
from mjlearn.data import Dataset

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs Linux /proc")

RUN_LOG = ("exploring:", "fitting ", "flying ")  # the lines `mjlearn run` prints while it works


def endless(verb: str, tmp) -> list[str]:
    """argv of `verb` with work that does not end by itself."""
    return {
        "robots": ["robots"],
        "rollout": ["rollout", "--robot", "crazyflie", "--seconds", "10000"],
        # many episodes, each as long as the default, within any machine's memory budget
        "collect": ["collect", "--robot", "crazyflie", "--episodes", "20000", "--out", f"{tmp}/d.npz"],
        "train": ["train", "--data", f"{tmp}/d.npz", "--model", "mlp", "--out", f"{tmp}/m"],
        "evaluate": ["evaluate", "--model", f"{tmp}/m", "--data", f"{tmp}/d.npz", "--out", f"{tmp}/e"],
        "run": [
            "run",
            "--robot",
            "crazyflie",
            "--explore-episodes",
            "20000",
            "--no-video",
            "--out",
            f"{tmp}/r",
        ],
        "compare": [
            "compare",
            "--robots",
            "crazyflie",
            "--models",
            "lstsq",
            "--seeds",
            "1",
            "--out",
            f"{tmp}/c",
        ],
        "sweep": ["sweep", "--quick", "--out", f"{tmp}/s"],
        "bench": ["bench", "--quick", "--out", f"{tmp}/b.json"],
    }[verb]


def assert_interrupted(child: Child, verb: str) -> None:
    code = child.finish()
    err = child.stderr
    assert code == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    lines = [line for line in stderr_lines(err) if not line.startswith(RUN_LOG)]
    assert lines == [f"mjlearn {verb}: interrupted"], err


VERBS = ("robots", "rollout", "collect", "train", "evaluate", "run", "compare", "sweep", "bench")


@pytest.mark.parametrize("verb", VERBS)
def test_sigint_while_importing_ends_any_verb_with_130_and_one_line(verb, tmp_path):
    child = Child(mjlearn_argv(*endless(verb, tmp_path)))
    child.wait_for_library("libtorch_cpu")  # deep inside `import torch`, which every verb does
    child.interrupt()
    assert_interrupted(child, verb)


@pytest.mark.parametrize(
    "moment, extra",
    [
        ("_multiarray_umath", ()),  # numpy's C core loading: the first heavy import
        ("libmujoco", ()),  # inside mujoco's pybind11 modules, where an interrupt used to be lost
        ("exploring:", ()),
        (
            "fitting ",
            ("--explore-episodes", "2", "--explore-steps", "20", "--model-option", "epochs=10000000"),
        ),
        ("flying ", ("--model", "oracle", "--seconds", "10000")),
    ],
)
def test_sigint_at_every_stage_of_run(moment, extra, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "metrics.json").write_text("{}")  # a finished earlier run: must not pass for this one
    argv = endless("run", tmp_path) + list(extra)
    child = Child(mjlearn_argv(*argv))
    if moment.startswith(("_", "lib")):
        child.wait_for_library(moment)
    else:
        child.wait_for_stderr(moment)
    child.interrupt()
    assert_interrupted(child, "run")
    names = os.listdir(out) if out.exists() else []
    assert not [n for n in names if is_partial(n)], names
    if moment.startswith(("_", "lib")):  # stopped before the run began: the earlier run is untouched
        assert names == ["metrics.json"] and (out / "metrics.json").read_text() == "{}"
    else:
        assert "metrics.json" not in names  # the folder does not look complete
    if moment == "fitting ":
        assert Dataset.load(out / "data.npz").n_episodes == 2  # what was finished is intact


def test_sigint_while_collecting_saves_the_finished_episodes(tmp_path):
    out = tmp_path / "d.npz"
    child = Child(mjlearn_argv(*endless("collect", tmp_path), "--steps", "20"))
    child.wait_for(lambda: re.search(r"\| *[1-9]\d*/20000", child.stderr), "a finished episode")
    child.interrupt()
    code = child.finish()
    assert code == 130, child.stderr
    assert stderr_lines(child.stderr)[-1] == "mjlearn collect: interrupted"
    assert "Traceback" not in child.stderr
    assert "(interrupted)" in child.stdout
    assert Dataset.load(out).n_episodes >= 1
