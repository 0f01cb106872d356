"""The grid runner: every cell once, resumable, the same results on any backend or worker count."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from mjlearn.core.fileio import write_json
from mjlearn.errors import ConfigError, MjlearnError
from mjlearn.experiments.grid import Cell, GridOptions, run_grid


def square_cell(config: dict, folder: Path) -> dict:
    """A pure cell: writes its folder, metrics.json last, and counts its own runs."""
    folder.mkdir(parents=True, exist_ok=True)
    runs = folder / "runs.txt"
    runs.write_text(runs.read_text() + "x" if runs.exists() else "x")
    metrics = {"value": config["x"] ** 2, "pid": os.getpid()}
    if config.get("fail"):
        raise ConfigError("this cell's config is bad")
    write_json(folder / "metrics.json", metrics)
    return metrics


def _cells(n: int, fail_at: int | None = None) -> list[Cell]:
    return [Cell(f"cell{i}", {"x": i, "fail": i == fail_at}) for i in range(n)]


def test_every_cell_runs_once_and_results_keep_grid_order(tmp_path):
    results = run_grid(_cells(5), square_cell, tmp_path, GridOptions(workers=1, progress=False))
    assert list(results) == [f"cell{i}" for i in range(5)]
    assert [r["value"] for r in results.values()] == [0, 1, 4, 9, 16]
    assert all((tmp_path / f"cell{i}" / "runs.txt").read_text() == "x" for i in range(5))


def test_two_workers_give_the_same_results_from_two_processes(tmp_path):
    one = run_grid(_cells(4), square_cell, tmp_path / "one", GridOptions(workers=1, progress=False))
    two = run_grid(_cells(4), square_cell, tmp_path / "two", GridOptions(workers=2, progress=False))
    assert [r["value"] for r in one.values()] == [r["value"] for r in two.values()]
    assert all(r["pid"] != os.getpid() for r in two.values())  # the cells ran in worker processes


def test_resume_recomputes_only_missing_cells(tmp_path):
    cells = _cells(4)
    run_grid(cells[:2], square_cell, tmp_path, GridOptions(workers=1, progress=False))  # "killed" after two
    (tmp_path / "cell2").mkdir()  # a cell that was in flight: folder but no metrics.json
    (tmp_path / "cell2" / "runs.txt").write_text("x")
    results = run_grid(cells, square_cell, tmp_path, GridOptions(workers=1, resume=True, progress=False))
    assert [r["value"] for r in results.values()] == [0, 1, 4, 9]
    runs = [(tmp_path / f"cell{i}" / "runs.txt").read_text() for i in range(4)]
    assert runs == ["x", "x", "xx", "x"]


def test_without_resume_every_cell_is_recomputed(tmp_path):
    run_grid(_cells(2), square_cell, tmp_path, GridOptions(workers=1, progress=False))
    run_grid(_cells(2), square_cell, tmp_path, GridOptions(workers=1, progress=False))
    assert (tmp_path / "cell0" / "runs.txt").read_text() == "xx"


def test_a_failing_cell_is_recorded_and_the_others_finish(tmp_path):
    results = run_grid(_cells(3, fail_at=1), square_cell, tmp_path, GridOptions(workers=1, progress=False))
    assert "this cell's config is bad" in results["cell1"]["error"]
    assert results["cell2"]["value"] == 4
    assert not (tmp_path / "cell1" / "metrics.json").exists()


def test_bad_options_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown backend 'dask'"):
        run_grid(_cells(1), square_cell, tmp_path, GridOptions(backend="dask"))
    with pytest.raises(ConfigError, match="workers must be >= 1"):
        run_grid(_cells(1), square_cell, tmp_path, GridOptions(workers=0))
    with pytest.raises(ConfigError, match="unique"):
        run_grid([Cell("a", {"x": 1}), Cell("a", {"x": 2})], square_cell, tmp_path, GridOptions())


def test_ray_backend_gives_the_same_results(tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'mjlearn[ray]')")
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray workers cannot import tests/
    local = run_grid(_cells(3), square_cell, tmp_path / "local", GridOptions(workers=1, progress=False))
    remote = run_grid(
        _cells(3), square_cell, tmp_path / "ray", GridOptions(backend="ray", workers=2, progress=False)
    )
    assert [r["value"] for r in local.values()] == [r["value"] for r in remote.values()]
    assert json.loads((tmp_path / "ray" / "cell2" / "metrics.json").read_text())["value"] == 4


def test_ray_backend_without_ray_says_how_to_install(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(MjlearnError, match=r"pip install 'mjlearn\[ray\]'"):
        run_grid(_cells(1), square_cell, tmp_path, GridOptions(backend="ray", progress=False))
