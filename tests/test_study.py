"""`mjlearn study`: axes over any run setting, the oracle once per combination it needs, every value
checked before any cell runs, one record per cell, and a table, figures and page made of real flights."""

from __future__ import annotations

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pytest
from matplotlib.image import imread

from mjlearn.cli import build_parser, main
from mjlearn.cli.study import study_from_args
from mjlearn.errors import ConfigError
from mjlearn.evaluation.statistics import quartiles, wilson_interval
from mjlearn.experiments.grid import GridOptions
from mjlearn.experiments.study import Axis, StudyConfig, cells, parse_axis
from mjlearn.experiments.study_estimate import cell_seconds, estimate

# Tiny real cells: 0.1 s Crazyflie flights on two 20-step exploration episodes, 20 x 3 MPC candidates.
SHORT = [
    "--robot",
    "crazyflie",
    "--seconds",
    "0.1",
    "--explore-steps",
    "20",
    "--planner-option",
    "samples=20",
    "--planner-option",
    "horizon=3",
    "--workers",
    "1",
]
# one evaluation flight a cell: the page's curves need cells that succeed after 2 episodes of data
TINY = [*SHORT, "--explore-episodes", "2", "--eval-episodes", "1"]
# lstsq (no lr), mlp at a sane and an absurd learning rate (training diverges), the oracle (no data).
AXES = [
    *("--vary", "model=lstsq,mlp,oracle", "--vary", "model.lr=0.001,1000000", "--vary", "noise=0,0.01"),
    *("--model-option", "epochs=3"),  # an mlp option: lstsq and the oracle do not get it
]


def study(*argv: str) -> StudyConfig:
    return study_from_args(build_parser().parse_args(["study", *argv]))


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A real study, filmed: 8 cells (lstsq 2 noise levels, mlp 2 lr x 2 noise, oracle 2 noise)."""
    out = tmp_path_factory.mktemp("study") / "tiny"
    assert main(["study", *AXES, *TINY, "--seeds", "1", "--video", "--out", str(out)]) == 0
    return out


def _records(folder: Path) -> dict[str, dict]:
    return {r["name"]: r for r in json.loads((folder / "results.json").read_text())["cells"]}


def test_axis_values_parse_in_their_fields_types():
    assert parse_axis("noise=0,0.01").values == (0.0, 0.01)
    assert parse_axis("explore_episodes=none,5").values == (None, 5)
    assert parse_axis("explore-episodes=2,5").field == "explore_episodes"
    assert parse_axis("video=true,false").values == (True, False)
    assert parse_axis("model.epochs=100,300").values == (100, 300)
    assert parse_axis("model.invariant_inputs=true,false").values == (True, False)
    assert parse_axis("planner.sigma=0.001,0.002").values == (0.001, 0.002)
    assert parse_axis("obs=full;roll,pitch,gz").values == ("full", "roll,pitch,gz")
    assert Axis("noise", (0.0, 0.01)).numeric and not Axis("obs", ("full", "imu")).numeric


def test_the_oracle_runs_once_per_combination_it_depends_on():
    grid = cells(study(*AXES, "--vary", "explore_episodes=2,5", *SHORT, "--seeds", "2"))
    names = [c.name for c in grid]
    assert len(names) == len(set(names))
    oracle = [c for c in grid if c.config.model == "oracle"]
    assert len(oracle) == 2 * 2  # per noise level and seed; not per data size or learning rate
    assert {dict(c.axes)["noise"] for c in oracle} == {0.0, 0.01}
    assert all(set(dict(c.axes)) == {"model", "noise"} for c in oracle)
    assert all(c.config.obs == "full" and c.config.model_options == () for c in oracle)
    lstsq = [c for c in grid if c.config.model == "lstsq"]
    assert len(lstsq) == 2 * 2 * 2  # noise x data x seed: lstsq has no learning rate
    assert all(c.config.model_options == () for c in lstsq)  # nor epochs, the fixed mlp option
    mlp = [c for c in grid if c.config.model == "mlp"]
    assert len(mlp) == 2 * 2 * 2 * 2
    assert {dict(c.config.model_options)["lr"] for c in mlp} == {0.001, 1e6}
    assert all(dict(c.config.model_options)["epochs"] == 3 for c in mlp)
    assert "crazyflie-mlp-mppi-model.lr=0.001-noise=0.01-explore_episodes=5-seed1" in names
    assert "crazyflie-oracle-mppi-noise=0.0-seed0" in names
    assert all(c.config.sim_threads == 1 and not c.config.video for c in grid)  # one core, no video


def test_adding_a_value_keeps_every_cells_name():
    before = {
        c.name: c.config
        for c in cells(study("--vary", "noise=0,0.01", "--vary", "model=lstsq,oracle", *TINY))
    }
    after = {
        c.name: c.config
        for c in cells(study("--vary", "noise=0,0.01,0.02", "--vary", "model=lstsq,oracle", *TINY))
    }
    assert before.items() <= after.items()
    assert len(after) == len(before) * 3 // 2


def test_cells_are_filmed_only_when_asked():
    assert not any(c.config.video for c in cells(study("--vary", "noise=0,0.01", *TINY)))
    assert all(c.config.video for c in cells(study("--vary", "noise=0,0.01", *TINY, "--video")))


def test_wilson_interval_and_quartiles():
    low, high = wilson_interval(9, 10)
    assert low == pytest.approx(0.5958, abs=1e-4) and high == pytest.approx(0.9821, abs=1e-4)
    assert wilson_interval(10, 10) == (pytest.approx(0.7225, abs=1e-4), 1.0)
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    assert quartiles([1.0, 2.0, 3.0, 4.0, None, float("nan")]) == {
        "median": 2.5,
        "q1": 1.75,
        "q3": 3.25,
        "n": 4,
    }


def test_every_cell_is_recorded_with_its_resolved_config_and_metrics(finished):
    records = _records(finished)
    assert len(records) == 8
    for record in records.values():
        config = record["config"]
        assert config["model"] in ("lstsq", "mlp", "oracle") and config["seconds"] == 0.1
        assert config["explore_episodes"] == 2 and config["objective"] == "hover"  # resolved
        assert "success" in record["metrics"] and "end_reason" in record["metrics"]
    assert records["crazyflie-mlp-mppi-model.lr=0.001-noise=0.01-seed0"]["config"]["noise"] == 0.01
    sane = records["crazyflie-mlp-mppi-model.lr=0.001-noise=0.0-seed0"]
    assert sane["config"]["model_options"] == {
        "epochs": 3,
        "invariant_inputs": True,
        "linear_skip": True,
        "lr": 0.001,
    }
    assert sane["metrics"]["seconds_aloft"] == pytest.approx(0.1)


def test_a_diverged_model_is_a_failed_flight_with_its_reason(finished):
    results = json.loads((finished / "results.json").read_text())
    diverged = _records(finished)["crazyflie-mlp-mppi-model.lr=1000000-noise=0.0-seed0"]["metrics"]
    assert diverged["success"] is False and diverged["end_reason"] == "error"
    assert "training diverged" in diverged["error"]
    row = next(r for r in results["rows"] if r["axes"] == {"model": "mlp", "model.lr": 1e6, "noise": 0.0})
    assert (row["success"], row["seeds"], row["failures"]) == (0, 1, {"error": 1})
    assert (row["n"], row["success_rate"], row["rms_median"], row["nonfinite"]) == (1, 0.0, None, 0)
    assert results["study"]["seed_list"] == [0] and results["study"]["seed_set"] == "tuning"
    table = (finished / "table.md").read_text()
    assert "| mlp | 1000000 | 0 | 0/1 | 0.00-0.79 |" in table and "error 1 |" in table
    assert "| oracle | — | 0.01 | 1/1 |" in table  # the oracle has no learning rate
    oracle = next(r for r in results["rows"] if r["axes"]["model"] == "oracle" and r["axes"]["noise"] == 0.01)
    (cell,) = oracle["cells"]
    factor = _records(finished)[cell]["metrics"]["realtime_factor"]  # one seed: the median is its own
    assert "real-time factor" in table.splitlines()[0] and f"| {factor:.2f} |" in table


def test_figures_are_drawn(finished):
    for name in ("curves.png", "heatmap.png", "index.html", "table.md"):
        assert (finished / name).stat().st_size > 0
    assert (finished / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_resume_after_adding_a_value_runs_only_the_new_cells(finished, tmp_path):
    out = tmp_path / "grown"
    shutil.copytree(finished, out)
    old = {p: p.stat().st_mtime_ns for p in (out / "cells").glob("*/metrics.json")}
    axes = [a.replace("noise=0,0.01", "noise=0,0.01,0.02") for a in AXES]
    assert main(["study", *axes, *TINY, "--seeds", "1", "--video", "--out", str(out), "--resume"]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in old.items())
    records = _records(out)
    assert len(records) == 8 + 4
    assert {r["axes"]["noise"] for r in records.values()} == {0.0, 0.01, 0.02}


def test_the_estimate_counts_finished_cells_and_scales_to_them(finished):
    grid = cells(study(*AXES, *TINY, "--seeds", "1", "--video"))
    done = estimate(grid, finished, GridOptions(workers=1, resume=True))
    assert (done.cells, done.done) == (8, 6)  # the two diverged cells wrote no metrics.json: they rerun
    walls = {n: r["metrics"]["wall_s"] for n, r in _records(finished).items() if "wall_s" in r["metrics"]}
    modelled = sum(cell_seconds(c.config) for c in grid if c.name in walls)
    measured = sum(walls.values())
    assert done.scale == pytest.approx(measured / modelled)
    assert "scaled" in done.line() and "2 to run" in done.line()
    again = estimate(grid, finished, GridOptions(workers=2, resume=False))
    assert again.done == 0 and again.seconds > done.seconds and "8 to run" in again.line()
    assert again.scale == done.scale and "scaled" in again.line() and "6 finished cells" in again.line()


def test_an_estimate_reads_in_seconds_below_a_minute_and_a_half():
    from mjlearn.experiments.study_estimate import Estimate

    assert "about 16 s on 2 workers" in Estimate(4, 0, 2, 16.4, 1.0).line()  # not "about 0 min"
    assert "about 10 min on 1 worker " in Estimate(40, 0, 1, 600.0, 1.0).line()


def test_dry_run_lists_cells_and_runs_none(tmp_path, capsys):
    out = tmp_path / "dry"
    assert main(["study", *AXES, *TINY, "--seeds", "2", "--dry-run", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 16 + 1 and lines[-1].startswith("estimate: 16 cells, 0 complete, 16 to run: about")
    assert "crazyflie-oracle-mppi-noise=0.01-seed1" in lines
    assert not out.exists()


@pytest.mark.parametrize(
    "argv, gist",
    [
        (("--vary", "nosuch=1"), "unknown study axis 'nosuch': expected one of "),
        (("--vary", "explore_episodes=2.5"), "--vary explore_episodes: '2.5' is not a whole number or none"),
        (("--vary", "noise=0,abc"), "--vary noise: 'abc' is not a finite number"),
        (("--vary", "explore_episodes="), "--vary explore_episodes: empty value"),
        (("--vary", "obs=full,,imu"), "--vary obs: empty value"),
        (("--vary", "noise"), "--vary expects FIELD=V1,V2,..., got 'noise'"),
        (("--vary", "noise=0,0.0"), "--vary noise: value 0.0 is given twice"),
        (("--vary", "robot=crazyflie", "--vary", "robot=ionocraft"), "--vary robot is given twice"),
        (
            ("--vary", "robot=crazyflie,ionocraft", "--robot", "crazyflie"),
            "--vary robot and --robot both set",
        ),
        (("--vary", "robot=crazyflie", "--robot", "ionocraft"), "--vary robot and --robot both set"),
        (
            ("--vary", "model.epochs=1,2", "--model-option", "epochs=3"),
            "--vary model.epochs and --model-option",
        ),
        (("--vary", "seed=1,2"), "--vary seed: seed is not an axis"),
        (("--vary", "model.epochz=1"), "no model in this study (mlp) has option 'epochz'"),
        (("--vary", "planner.samplez=1"), "unknown planner option 'samplez'"),
        (("--vary", "model=lstsq,mpl"), "unknown model 'mpl'"),
        (("--vary", "explore_episodes=0,1"), "explore_episodes must be a whole number >= 1"),
        (("--seeds", "0"), "--seeds must be >= 1, got 0"),
        (("--seeds", "report", "--seed", "3"), "--seed 3 with --seeds report"),
        (("--seeds", "1,1"), "--seeds 1,1: seed 1 is given twice"),
        (("--seeds", "evens"), "--seeds expects report, tuning, a count N or seeds and ranges"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_started(tmp_path, capsys, argv, gist):
    out = tmp_path / "never"
    assert main(["study", *argv, "--out", str(out)]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in lines[0]
    assert gist in lines[0]
    assert not out.exists()


def test_a_study_config_refuses_an_axis_fixed_in_its_base():
    from mjlearn.experiments.config import RunConfig

    with pytest.raises(ConfigError, match="--vary noise and --noise both set noise"):
        StudyConfig(axes=(Axis("noise", (0.0, 0.1)),), base=RunConfig(noise=0.2, video=False))


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium; scripts/setup.sh does)"
)


def _chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
    ]
    return subprocess.run([CHROMIUM, *flags, *args], capture_output=True, text=True, timeout=180, check=True)


class _Targets(HTMLParser):
    """Every img src, a href and element id of a page."""

    def __init__(self):
        super().__init__()
        self.images, self.links, self.ids = [], [], set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs["src"])
        if tag == "a":
            self.links.append(attrs["href"])
        if "id" in attrs:
            self.ids.add(attrs["id"])


@needs_chromium
def test_the_page_in_a_headless_browser_shows_table_figures_and_every_cell(finished, tmp_path):
    page = (finished / "index.html").as_uri()
    dom = _Targets()
    dom.feed(_chromium(tmp_path / "profile", "--dump-dom", page).stdout)
    assert {"curves.png", "heatmap.png"} <= set(dom.images)
    flights = [src for src in dom.images if src.endswith("/flight.png")]
    assert len(flights) == 6  # every cell but the two diverged ones, which never flew
    assert sum(href.endswith("/flight.mp4") for href in dom.links) == 6
    for target in [*dom.images, *dom.links]:
        if target.startswith("#"):
            assert target[1:] in dom.ids, target
        else:
            assert "://" not in target and not target.startswith("/"), target  # relative: opens offline
            assert (finished / unquote(target)).is_file(), target
    shot = tmp_path / "page.png"
    _chromium(tmp_path / "profile", "--window-size=1280,1800", f"--screenshot={shot}", page)
    pixels = imread(shot)[..., :3]
    header = np.all(np.abs(pixels - 0xF0 / 255) < 0.01, axis=-1)  # the table header's grey
    assert header.sum() > 2000, "no table header in the screenshot"
    blue = np.all(np.abs(pixels - np.array([0x1F, 0x77, 0xB4]) / 255) < 0.03, axis=-1)  # curves' first line
    assert blue.sum() > 200, "no drawn curve in the screenshot"
    rows, _ = np.nonzero(blue)
    assert rows.min() > np.nonzero(header)[0].min()  # the figures come below the table


def test_a_controller_axis_tabulates_flights_without_a_planner(tmp_path, capsys):
    # the LQR on the lstsq fit and on MuJoCo's linearisation (the oracle): no MPC, one decision time
    argv = ["study", *TINY, "--vary", "model=lstsq,oracle", "--vary", "controller=mpc,lqr", "--seeds", "1"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "results.json").read_text())["rows"]
    kinds = {(r["axes"]["model"], r["axes"]["controller"]) for r in rows}
    assert kinds == {("lstsq", "mpc"), ("lstsq", "lqr"), ("oracle", "mpc"), ("oracle", "lqr")}
    lqr = next(r for r in rows if r["axes"] == {"model": "lstsq", "controller": "lqr"})
    assert lqr["mpc_ms_median"]["median"] is None and lqr["decision_ms_median"]["median"] > 0
    assert "| lstsq | lqr |" in (tmp_path / "table.md").read_text()


def test_the_figure_title_names_the_fixed_robot_and_the_flight_length_when_given():
    from mjlearn.experiments.study_outputs import figure_title

    report = study("--robot", "crazyflie", "--vary", "noise=0,0.01")
    assert figure_title(report) == "crazyflie hover (20 report seeds)"
    given = study("--robot", "crazyflie", "--seconds", "2", "--vary", "noise=0,0.01", "--seeds", "2")
    assert figure_title(given) == "crazyflie hover (2 tuning seeds, 2 s flights)"
    assert (
        figure_title(study("--vary", "noise=0,0.01", "--seeds", "5000-5002")) == "ionocraft hover (3 seeds)"
    )
