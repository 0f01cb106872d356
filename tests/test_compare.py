"""`mjlearn compare`, a preset of `mjlearn study`: a real grid gives the same table on every backend and
worker count."""

from __future__ import annotations

import json

import pytest

from mjlearn.bench.grid import small_grid
from mjlearn.cli import main
from mjlearn.experiments.compare import cells, compare
from mjlearn.experiments.grid import GridOptions

TINY = small_grid(quick=True)  # 2 robots x (lstsq, mlp, oracle) x 2 seeds of 0.1 s flights
TIMING = ("mpc_ms_median", "decision_ms_median", "realtime_factor")  # wall-time figures


def _table(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows]


def test_the_grid_has_every_cell_and_the_oracle():
    names = [c.name for c in cells(TINY)]
    assert len(names) == 2 * 3 * 1 * 2 and len(set(names)) == len(names)
    assert "ionocraft-oracle-random-seed1" in names
    lstsq = next(c for c in cells(TINY) if c.config.model == "lstsq")
    assert lstsq.config.model_options == ()  # epochs is an MLP option: lstsq does not get it


def test_same_table_through_one_worker_two_workers_and_ray(tmp_path):
    one = compare(TINY, tmp_path / "one", GridOptions(workers=1, progress=False))
    two = compare(TINY, tmp_path / "two", GridOptions(workers=2, progress=False))
    assert _table(one) == _table(two)
    assert all(not row["errors"] for row in one)
    assert {(r["axes"]["robot"], r["axes"]["model"]) for r in one} >= {
        ("ionocraft", "oracle"),
        ("crazyflie", "mlp"),
    }
    for name in ("table.md", "results.json", "compare.png", "curves.png", "index.html"):
        assert (tmp_path / "one" / name).stat().st_size > 0
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'mjlearn[ray]')")
    ray = compare(TINY, tmp_path / "ray", GridOptions(backend="ray", workers=2, progress=False))
    assert _table(one) == _table(ray)


def test_resume_recomputes_only_the_missing_cells(tmp_path, capsys):
    argv = [
        "compare",
        "--robots",
        "crazyflie",
        "--models",
        "lstsq",
        "--planners",
        "random",
        "--seeds",
        "2",
        "--seconds",
        "0.1",
        "--explore-episodes",
        "2",
        "--workers",
        "1",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    done = sorted((tmp_path / "cells").glob("*/metrics.json"))
    assert len(done) == 4
    victim = done[0]
    kept = {p: p.stat().st_mtime_ns for p in done[1:]}
    victim.unlink()  # as if the grid had been killed while this cell was in flight
    assert main([*argv, "--resume"]) == 0
    assert victim.exists()
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())
    results = json.loads((tmp_path / "results.json").read_text())
    assert len(results["cells"]) == 4
    assert {r["name"] for r in results["cells"]} == {p.parent.name for p in done}
    assert results["resume"] == {"reused": 3, "rerun": 0, "missing": 1}
    captured = capsys.readouterr()
    assert "| crazyflie | oracle | random | 2/2 |" in captured.out
    assert "resume: 3 cells reused, 0 rerun (their config changed), 1 not finished before" in captured.err
    other = [a if a != "0.1" else "0.12" for a in argv]  # --seconds changed: no cell may be reused
    assert main([*other, "--resume"]) == 0
    assert (
        "resume: 0 cells reused, 4 rerun (their config changed), 0 not finished before"
        in capsys.readouterr().err
    )
    results = json.loads((tmp_path / "results.json").read_text())
    assert all(c["metrics"]["seconds_aloft"] == pytest.approx(0.12) for c in results["cells"])
