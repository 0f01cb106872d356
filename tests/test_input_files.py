"""Every input is a file of the kind expected, never replaced by an output, and nothing non-finite is
written: each case as the CLI shows it (one line, its exit code, nothing lost)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from lambert_logs import crazyflie_log
from processes import DEADLINE_S, mjlearn_argv
from test_errors_cli import one_line
from test_import import edited

from mjlearn.cli import main
from mjlearn.core.fileio import CONFIG_MAX_BYTES, protected_inputs, write_json
from mjlearn.data import Dataset
from mjlearn.data.importers import import_log
from mjlearn.errors import DatasetError, OutputPathError
from mjlearn.experiments.grid import CELL_FILE, METRICS_FILE, Cell, GridOptions, resume_plan, run_grid
from mjlearn.robots import MODELS_XML

IMPORT = ["import", "--format", "lambert-sas"]


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    return crazyflie_log(tmp_path_factory.mktemp("logs") / "cf.csv", flights=3, steps=10)


@pytest.fixture(scope="module")
def dataset(log, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "cf.npz"
    import_log(log, "lambert-sas")[0].save(path)
    return path


def _huge_linax(names, rows):
    rows[3][names.index("linax_0tx")] = "1e308"  # file line 5; 1e308 g is inf in m/s^2
    return names, rows


# -- importers never write a non-finite value ----------------------------------------------------------
def test_a_value_not_finite_in_mjlearns_units_is_a_bad_row_and_never_stored(log, tmp_path, capsys):
    huge = edited(log, tmp_path / "huge.csv", _huge_linax)
    out = tmp_path / "real.npz"
    assert main([*IMPORT, str(huge), "--out", str(out), "--accel-units", "g"]) == 0
    printed = capsys.readouterr().out
    assert "1 of 29 rows dropped (1 with values not finite in mjlearn's units)" in printed, printed
    data = Dataset.load(out)
    assert data.n_transitions == 28 and np.isfinite(data.observations).all()
    assert main(["train", "--data", str(out), "--model", "lstsq", "--out", str(tmp_path / "m")]) == 0

    refused = tmp_path / "refused.npz"
    argv = [*IMPORT, str(huge), "--out", str(refused), "--accel-units", "g", "--on-bad-row", "error"]
    assert main(argv) == 3
    err = one_line(capsys.readouterr().err)
    assert "huge.csv line 5: linax_0tx is 1e+308, which is not finite once converted" in err, err
    assert "(x 9.80665)" in err and not refused.exists()


def test_no_dataset_is_written_holding_nan_or_inf(log, tmp_path):
    data, _ = import_log(log, "lambert-sas")
    data.observations[2, 1] = np.inf
    with pytest.raises(DatasetError, match=r"not writing bad.npz: observations row 2 \(gy\) is inf"):
        data.save(tmp_path / "bad.npz")
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary left


# -- no output replaces an input -------------------------------------------------------------------------
def _refused_as_input(capsys, argv: list[str], *inputs: Path) -> None:
    before = {path: path.read_bytes() for path in inputs}
    assert main(argv) == 2
    err = one_line(capsys.readouterr().err)
    assert "is the same file as the input" in err and "choose another path" in err, err
    for path, content in before.items():
        assert path.read_bytes() == content
        assert not [p for p in path.parent.iterdir() if ".partial" in p.name]


@pytest.mark.parametrize("spelling", ["itself", "another spelling", "a hard link"])
def test_import_never_replaces_its_log(log, tmp_path, capsys, spelling):
    source = Path(shutil.copy(log, tmp_path / "cf.csv"))
    (tmp_path / "sub").mkdir()
    out = {"itself": source, "another spelling": tmp_path / "sub" / ".." / "cf.csv"}.get(spelling)
    if out is None:
        out = tmp_path / "link.csv"
        os.link(source, out)
    _refused_as_input(capsys, [*IMPORT, str(source), "--out", str(out)], source)


def test_export_never_replaces_its_dataset(dataset, tmp_path, capsys):
    data = Path(shutil.copy(dataset, tmp_path / "data.npz"))
    _refused_as_input(capsys, ["export", str(data), "--format", "mbrl", "--out", str(data)], data)


def test_train_never_writes_its_model_over_its_data(dataset, tmp_path, capsys):
    out = tmp_path / "m"
    out.mkdir()
    data = Path(shutil.copy(dataset, out / "model.pt"))
    _refused_as_input(capsys, ["train", "--data", str(data), "--model", "lstsq", "--out", str(out)], data)


def test_collect_never_writes_over_its_robot_file_or_its_config(tmp_path, capsys):
    robot = Path(shutil.copy(MODELS_XML / "crazyflie.xml", tmp_path / "cf.xml"))
    _refused_as_input(capsys, ["collect", "--robot", str(robot), "--out", str(robot)], robot)
    config = tmp_path / "collect.toml"
    config.write_text(f"out = {json.dumps(str(config))}\nepisodes = 1\n")
    _refused_as_input(capsys, ["collect", "--config", str(config)], config)


def test_every_writer_refuses_an_input_even_at_the_write(tmp_path):
    source = tmp_path / "in.json"
    source.write_text("{}")
    with protected_inputs([source, "crazyflie", tmp_path]), pytest.raises(OutputPathError):
        write_json(tmp_path / "." / "in.json", {"replaced": True})
    assert source.read_text() == "{}"
    write_json(source, {"after": True})  # once the command is over, it is a file like any other
    assert json.loads(source.read_text()) == {"after": True}


# -- every input a regular file, read with a size cap -----------------------------------------------------
def test_a_config_on_a_fifo_is_refused_at_once(tmp_path):
    fifo = tmp_path / "run.toml"
    os.mkfifo(fifo)  # nobody writes it: reading it would block for ever
    result = subprocess.run(
        mjlearn_argv("run", "--config", str(fifo), "--print-config"),
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
    )
    assert result.returncode == 2
    assert "is a FIFO, not a regular file: expected a TOML file" in one_line(result.stderr)


def _big(path: Path) -> Path:
    path.write_text("# " + "x" * CONFIG_MAX_BYTES + "\n")
    return path


@pytest.mark.parametrize(
    "make, gist",
    [
        (lambda tmp: Path("/dev/zero"), "'/dev/zero' is a character device, not a regular file"),
        (lambda tmp: tmp, "is a folder: expected a TOML file"),
        (lambda tmp: _big(tmp / "big.toml"), "holds more than the 1 MiB mjlearn reads of one"),
        (lambda tmp: _write(tmp / "bin.toml", b"seed = \xff\n"), "is not valid TOML"),
        (lambda tmp: _write(tmp / "deep.toml", b"a = " + b"[" * 100_000), "nests too deeply"),
        (lambda tmp: _write(tmp / "int.toml", b"seed = " + b"9" * 5000), "is not valid TOML"),
    ],
    ids=["device", "folder", "too-large", "not-utf8", "deep", "huge-int"],
)
def test_a_config_that_is_not_a_small_toml_file_is_one_line(tmp_path, capsys, make, gist):
    assert main(["run", "--config", str(make(tmp_path)), "--print-config"]) == 2
    assert gist in one_line(capsys.readouterr().err)


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


def test_a_log_or_a_dataset_on_a_fifo_is_refused_as_a_bad_file(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert main([*IMPORT, str(fifo), "--out", str(tmp_path / "o.npz")]) == 3
    assert "log file" in (err := one_line(capsys.readouterr().err)) and "is a FIFO" in err
    assert main(["train", "--data", str(fifo), "--model", "lstsq", "--out", str(tmp_path / "m")]) == 3
    assert "dataset file" in (err := one_line(capsys.readouterr().err)) and "is a FIFO" in err


# -- config files: every long flag a key, none twice ------------------------------------------------------
@pytest.mark.parametrize(
    "text, twice",
    [
        ("no_video = true\nno-video = false\n", "sets --no-video twice, as 'no_video' and 'no-video'"),
        ("terminal-cost = true\nno-terminal-cost = true\n", "sets --terminal-cost twice"),
    ],
)
def test_a_flag_set_twice_in_one_file_is_refused(tmp_path, capsys, text, twice):
    config = _write(tmp_path / "run.toml", text.encode())
    assert main(["run", "--config", str(config), "--print-config"]) == 2
    assert twice in one_line(capsys.readouterr().err)


def test_every_long_flag_works_as_a_key(tmp_path, capsys):
    printed = {}
    for text in ("no-terminal-cost = true", "terminal-cost = true", "no-offset-free = true"):
        config = _write(tmp_path / "run.toml", f'robot = "crazyflie"\n{text}\n'.encode())
        assert main(["run", "--config", str(config), "--print-config"]) == 0, capsys.readouterr().err
        printed[text] = json.loads(capsys.readouterr().out)
    assert printed["no-terminal-cost = true"]["terminal_cost"] is False
    assert printed["terminal-cost = true"]["terminal_cost"] is True
    assert printed["no-offset-free = true"]["offset_free"] is False


# -- study --resume: an unreadable cell is rerun, with a note ---------------------------------------------
def _square(config: dict, folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    metrics = {"value": config["x"] ** 2}
    write_json(folder / METRICS_FILE, metrics)
    return metrics


UNREADABLE = [
    (CELL_FILE, b'\xff\xfe{"config_hash": 1}', "is not UTF-8 text"),
    (CELL_FILE, b"[" * 100_000, "nests too deeply"),
    (CELL_FILE, b'"a string"', "holds str, not a JSON object"),
    (METRICS_FILE, b"9" * 5000, "is not valid JSON"),
    (METRICS_FILE, b"[1, 2]", "holds list, not a JSON object"),
]


@pytest.mark.parametrize("name, content, gist", UNREADABLE, ids=[g for _, _, g in UNREADABLE])
def test_a_cell_whose_record_cannot_be_read_is_rerun_with_a_note(tmp_path, name, content, gist):
    cells = [Cell(f"cell{i}", {"x": i}) for i in range(2)]
    options = GridOptions(workers=1, progress=False)
    run_grid(cells, _square, tmp_path, options)
    (tmp_path / "cell1" / name).write_bytes(content)
    plan = resume_plan(cells, tmp_path)
    assert (plan.reused, plan.missing) == (("cell0",), ("cell1",)) and plan.rerun == ()
    assert "1 with unreadable records, rerun: cell record" in plan.line() and gist in plan.line()
    again = run_grid(cells, _square, tmp_path, GridOptions(workers=1, progress=False, resume=True))
    assert again == {"cell0": {"value": 0}, "cell1": {"value": 1}}
    assert resume_plan(cells, tmp_path).reused == ("cell0", "cell1")  # rewritten, readable again


def test_study_resume_reruns_cells_with_unreadable_records(tmp_path, capsys):
    out = tmp_path / "study"
    argv = [
        *("study", "--robot", "crazyflie", "--model", "oracle", "--seconds", "0.1", "--seeds", "1"),
        *("--vary", "noise=0,0.01", "--planner-option", "samples=20", "--planner-option", "horizon=3"),
        *("--workers", "1", "--out", str(out)),
    ]
    assert main(argv) == 0, capsys.readouterr().err
    capsys.readouterr()
    first, second = sorted((out / "cells").iterdir())
    (first / CELL_FILE).write_bytes(b"\xff\xfe{")
    (second / METRICS_FILE).write_bytes(b"[" * 100_000)
    assert main([*argv, "--resume"]) == 0
    err = capsys.readouterr().err
    assert "resume: 0 cells reused, 0 rerun (their config changed), 2 not finished before; 2 with " in err
    assert "unreadable records, rerun" in err and "is not UTF-8 text" in err and "Traceback" not in err
    for cell in (first, second):
        assert isinstance(json.loads((cell / METRICS_FILE).read_text()), dict)
        assert "config_hash" in json.loads((cell / CELL_FILE).read_text())
