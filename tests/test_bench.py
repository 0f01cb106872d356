"""scripts/bench.py --quick: every section measured, every figure a finite number (no speed asserted)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from processes import DEADLINE_S

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench.py"
REQUIRED = (
    "loop_vs_dm_control",
    "loop_vs_mj_step",
    "fastpath_vs_rollout",
    "mpc_ms",
    "mpc_floor_ms",
    "mpc_floor_ratio",
    "realtime_factor",
    "oracle_ms",
    "mpc_gpu",
    "policy_us",
    "train_s_per_epoch",
    "render_fps",
    "encode_fps",
    "run_s",
    "machine",
)
POSITIVE = ("ratio", "fps", "_ms", "_us", "s_per_epoch", "N1000", "N5000", "seconds", "rate", "gflops")


def leaves(prefix: str, value):
    if isinstance(value, dict):
        for key, item in value.items():
            yield from leaves(f"{prefix}.{key}", item)
    else:
        yield prefix, value


def test_quick_bench_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=3 * DEADLINE_S,  # the whole quick benchmark, on a possibly loaded machine
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(out.read_text())
    for key in REQUIRED:
        assert key in results and "error" not in results[key], key
    numbers = [
        (k, v) for k, v in leaves("", results) if isinstance(v, (int, float)) and not isinstance(v, bool)
    ]
    assert len(numbers) > 40
    for name, value in numbers:
        assert math.isfinite(value) and value >= 0, name
        if any(tag in name.rsplit(".", 1)[-1] for tag in POSITIVE):
            assert value > 0, name
    assert "loop_vs_dm_control.ratio" in done.stdout  # the table names every figure


AB = SCRIPT.with_name("ab_decisions.py")


def test_ab_decisions_times_an_exported_commit_against_this_checkout(tmp_path):
    out = tmp_path / "ab.json"
    done = subprocess.run(
        [sys.executable, str(AB), "--before", "HEAD", "--pairs", "4", "--out", str(out), "mlp:shooting:20:3"],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(out.read_text())
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=AB.parents[1], capture_output=True, text=True)
    assert results["before"] == results["after"] == head.stdout.strip()
    row = results["cases"]["mlp:shooting:20:3"]
    assert row["pairs"] == 4 and row["before_ms"] > 0 and row["after_ms"] > 0
    assert all(math.isfinite(row[k]) and row[k] > 0 for k in ("ratio", "ratio_q25", "ratio_q75"))
    assert "machine" in results and results["machine"]["torch_threads"] == 1


def test_ab_decisions_refuses_an_unknown_commit_in_one_line():
    done = subprocess.run(
        [sys.executable, str(AB), "--before", "no-such-commit", "mlp:shooting:20:3"],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
    )
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip() == "ab_decisions: 'no-such-commit' is not a commit of this repository"


def test_gpu_section_measures_on_the_device_it_is_given_and_skips_without_cuda():
    """The GPU figures' code path, run on the CPU: every decision timed against its floor, the seed's
    N x T as a rate; without CUDA the section measures nothing and says why."""
    import torch

    from mjlearn.bench.gpu import SEED_HZ, SEED_SIZE, mpc_gpu

    if not torch.cuda.is_available():
        assert "no CUDA device" in mpc_gpu(quick=True)["skipped"]
    results = mpc_gpu(quick=True, device="cpu")
    assert results["device"] == "cpu"
    n, horizon = SEED_SIZE
    for planner in ("shooting", "random"):
        small, seed_size = results[f"mlp.{planner}.N1000_T10"], results[f"mlp.{planner}.N{n}_T{horizon}"]
        for entry in (small, seed_size):
            assert entry["mpc_ms"] > 0 and entry["noise_ms"] > 0
        # one matmul rate for every floor: the floors scale with the rows the network evaluates
        assert seed_size["floor_ms"] / small["floor_ms"] == pytest.approx(n * horizon / (1000 * 10))
    seed = results["seed_reference"]
    assert seed["reference_hz"] == SEED_HZ
    assert seed["shooting_hz"] == pytest.approx(1e3 / results[f"mlp.shooting.N{n}_T{horizon}"]["mpc_ms"])


TICK_S = 0.02  # two ticks of the coarsest file-time clock (HZ = 100): mtimes are stamped per tick


def test_study_overhead_times_a_lockstep_batch_once(tmp_path):
    """A study's batch of 2 cells (one robot, model and noise, 2 seeds, flown in lockstep) is one task:
    its span covers each cell's own wall time and fits in the study's, and `--lockstep off` makes each
    cell its own task. Tasks with set file times sum their spans, first cell.json to newest file."""
    import dataclasses
    import os
    import time

    from mjlearn.bench.grid import _short_runs, grid_tasks, tasks_seconds
    from mjlearn.experiments.grid import CELL_FILE, GridOptions
    from mjlearn.experiments.study import Axis, StudyConfig, run_study
    from mjlearn.experiments.study import cells as study_cells

    study = StudyConfig(axes=(Axis("robot", ("crazyflie",)),), seeds=2, base=_short_runs(True))
    grid = [c.cell for c in study_cells(study)]
    options = GridOptions(workers=1, progress=False, lockstep="auto")
    tasks = grid_tasks(grid, options)
    assert [len(task) for task in tasks] == [2]
    assert grid_tasks(grid, dataclasses.replace(options, lockstep="off")) == [[c] for c in grid]
    start = time.perf_counter()
    run_study(study, tmp_path / "study", options)
    seconds = time.perf_counter() - start
    cells_dir = tmp_path / "study" / "cells"
    walls = [json.loads((cells_dir / c.name / "metrics.json").read_text())["wall_s"] for c in grid]
    span = tasks_seconds(tasks, cells_dir)
    assert max(walls) - TICK_S <= span <= seconds + TICK_S
    for index, cell in enumerate(grid):  # cell.json at 1 and 2 s, every other file at 10 and 11 s
        for path in (cells_dir / cell.name).rglob("*"):
            os.utime(path, (10.0 + index, 10.0 + index))
        os.utime(cells_dir / cell.name / CELL_FILE, (1.0 + index, 1.0 + index))
    assert tasks_seconds(tasks, cells_dir) == 11.0 - 1.0
    assert tasks_seconds([[c] for c in grid], cells_dir) == (10.0 - 1.0) + (11.0 - 2.0)
