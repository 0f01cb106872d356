"""Grids that can be trusted overnight: resume only what still matches, no orphaned workers, a prompt
Ctrl-C that keeps the finished cells, and no option key silently dropped."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from processes import Child, alive, children, mjlearn_argv, stderr_lines, wait_until
from test_grid import square_cell

from mjlearn.errors import ConfigError
from mjlearn.experiments.compare import cells
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.grid import CELL_FILE, Cell, GridOptions, resume_plan, run_grid

ONE = GridOptions(workers=1, progress=False)


def _cells(**change) -> list[Cell]:
    return [Cell(f"cell{i}", {"x": i, **change}) for i in range(3)]


def _runs(folder: Path) -> list[str]:
    return [(folder / f"cell{i}" / "runs.txt").read_text() for i in range(3)]


@pytest.mark.parametrize(
    "changed, how",
    [
        (_cells(seconds=2.0), "a setting removed"),
        ([Cell(f"cell{i}", {"x": i, "fail": False, "seconds": 3.0}) for i in range(3)], "a value changed"),
        (None, "the cell's record lost"),  # a folder from before records existed
    ],
)
def test_resume_reruns_every_cell_whose_config_does_not_match(tmp_path, changed, how):
    first = [Cell(f"cell{i}", {"x": i, "fail": False, "seconds": 2.0}) for i in range(3)]
    run_grid(first, square_cell, tmp_path, ONE)
    if changed is None:
        for i in range(3):
            (tmp_path / f"cell{i}" / CELL_FILE).unlink()
        changed = first
    plan = resume_plan(changed, tmp_path)
    assert (len(plan.reused), len(plan.rerun), len(plan.missing)) == (0, 3, 0), how
    run_grid(changed, square_cell, tmp_path, GridOptions(workers=1, resume=True, progress=False))
    assert _runs(tmp_path) == ["xx", "xx", "xx"], how
    again = run_grid(changed, square_cell, tmp_path, GridOptions(workers=1, resume=True, progress=False))
    assert _runs(tmp_path) == ["xx", "xx", "xx"]  # now they match: reused
    assert [r["value"] for r in again.values()] == [0, 1, 4]


def test_a_rerun_cell_that_fails_is_not_left_looking_finished(tmp_path):
    run_grid(_cells(fail=False), square_cell, tmp_path, ONE)
    run_grid(_cells(fail=True), square_cell, tmp_path, ONE)  # every cell fails this time
    assert not list(tmp_path.glob("*/metrics.json"))  # the old results do not pass for the new ones
    plan = resume_plan(_cells(fail=True), tmp_path)
    assert len(plan.missing) == 3


def _compare(*models: str, options: tuple = ()) -> CompareConfig:
    return CompareConfig(
        robots=("crazyflie",),
        models=models,
        planners=("random",),
        seeds=1,
        base=RunConfig(video=False, seconds=0.1),
        model_options=options,
    )


@pytest.mark.parametrize(
    "models, option, gist",
    [
        (("lstsq",), ("epochs", 5), "--model-option epochs: no model in this comparison has it"),
        (("lstsq", "mlp"), ("epohcs", 5), "--model-option epohcs: no model in this comparison has it"),
        (("oracle",), ("ridge", 0.1), "--model-option ridge: no model in this comparison has it"),
    ],
)
def test_an_option_key_no_model_of_the_grid_has_is_refused(models, option, gist):
    with pytest.raises(ConfigError, match=gist):
        _compare(*models, options=(option,))


def test_an_option_key_some_models_have_goes_to_those_only():
    grid = cells(_compare("lstsq", "mlp", options=(("ridge", 0.1), ("epochs", 7))))
    options = {c.config.model: dict(c.config.model_options) for c in grid}
    assert options["lstsq"] == {"ridge": 0.1}
    assert options["mlp"]["epochs"] == 7 and "ridge" not in options["mlp"]
    assert options["oracle"] == {}


GRID = (
    "compare",
    "--robots",
    "crazyflie",
    "--models",
    "lstsq",
    "--planners",
    "random",
    "--seeds",
    "8",  # 16 cells: far more than can finish while the test acts
    "--lockstep",
    "off",  # one cell a task: a lockstep batch would finish its cells together
    "--seconds",
    "0.1",
    "--explore-episodes",
    "2",
    "--workers",
    "2",
)


def _finished(folder: Path) -> int:
    return len(list((folder / "cells").glob("*/metrics.json")))


@pytest.mark.parametrize("whom", ["parent", "group"])  # kill -INT PID, or Ctrl-C in a terminal
def test_sigint_stops_dispatching_at_once_and_keeps_finished_cells(tmp_path, whom):
    child = Child(mjlearn_argv(*GRID, "--out", str(tmp_path)), new_session=True)
    child.wait_for(lambda: _finished(tmp_path) >= 1, "a finished cell")
    os.killpg(child.pid, signal.SIGSTOP)  # the whole grid: parent and workers
    workers = children(child.pid)
    done = _finished(tmp_path)
    (os.kill if whom == "parent" else os.killpg)(child.pid, signal.SIGINT)
    os.killpg(child.pid, signal.SIGCONT)
    assert child.finish() == 130, child.stderr
    assert stderr_lines(child.stderr) == ["mjlearn compare: interrupted"], child.stderr
    wait_until(lambda: not any(alive(pid) for pid in workers), "every worker gone")
    after = _finished(tmp_path)
    assert done <= after <= done + 2  # at most the two cells in flight finished; nothing new started
    assert after < 16
    assert not (tmp_path / "results.json").exists()  # the grid is not complete
    for path in (tmp_path / "cells").glob("*/metrics.json"):
        json.loads(path.read_text())  # the finished cells are whole


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_parent_ends_its_workers(tmp_path, sig):
    child = Child(mjlearn_argv(*GRID, "--out", str(tmp_path)), new_session=True)
    child.wait_for(lambda: list((tmp_path / "cells").glob(f"*/{CELL_FILE}")), "a cell started")
    workers = children(child.pid)
    assert workers
    child.interrupt(sig)
    child.finish()
    wait_until(lambda: not any(alive(pid) for pid in workers), "every worker gone")
