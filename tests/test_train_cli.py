"""`mjlearn train` and `mjlearn evaluate` end to end on a tiny dataset, and their errors."""

from __future__ import annotations

import json

import pytest
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)

from mjlearn.cli import main


@pytest.fixture(scope="module")
def data_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    train, test = root / "train.npz", root / "test.npz"
    flight(episodes=6, steps=60).save(train)
    flight(episodes=3, steps=60, seed=1).save(test)
    other = flight("crazyflie", episodes=3, steps=20).save(root / "crazyflie.npz")
    return train, test, other


@pytest.mark.parametrize("model", ("mlp", "lstsq"))
def test_train_then_evaluate(model, data_files, tmp_path, capsys):
    train, test, _ = data_files
    extra = ["--epochs", "3", "--hidden", "16", "--layers", "1"] if model == "mlp" else []
    assert main(["train", "--data", str(train), "--model", model, "--out", str(tmp_path / "m"), *extra]) == 0
    printed = capsys.readouterr().out
    assert "held-out" in printed and "vx" in printed and "constant" in printed  # wz: pure rounding
    metrics = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert metrics["model"] == model and metrics["episodes"] == {"train": 4, "validation": 1, "test": 1}
    assert metrics["test"]["nmse"]["wz"] is None and metrics["test"]["mean_nmse"] > 0
    if model == "mlp":
        assert metrics["config"]["hidden"] == 16 and len(metrics["fit"]["train_loss"]) == 3
    out = tmp_path / "eval"
    assert (
        main(
            [
                "evaluate",
                "--model",
                str(tmp_path / "m"),
                "--data",
                str(test),
                "--out",
                str(out),
                "--horizon",
                "12",
                "--starts",
                "30",
            ]
        )
        == 0
    )
    kstep = json.loads((out / "kstep.json").read_text())
    assert kstep["kstep"]["horizon"] == 12 and len(kstep["kstep"]["groups"]["velocity"]) == 12
    assert kstep["kstep"]["n_starts"] == 30
    for png in ("trajectories.png", "kstep.png"):
        assert (out / png).stat().st_size > 10_000


def test_train_with_separate_validation_data(data_files, tmp_path):
    train, test, _ = data_files
    assert (
        main(
            [
                "train",
                "--data",
                str(train),
                "--val-data",
                str(test),
                "--model",
                "lstsq",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["episodes"] == {"train": 5, "validation": 3, "test": 1}


def test_errors_are_one_line_with_non_zero_exit(data_files, tmp_path, capsys):
    train, test, other = data_files
    assert main(["train", "--data", str(train), "--model", "lstsq", "--out", str(tmp_path / "m")]) == 0
    capsys.readouterr()
    assert (
        main(["evaluate", "--model", str(tmp_path / "m"), "--data", str(other), "--out", str(tmp_path)]) == 3
    )
    assert "made for robot 'ionocraft', not 'crazyflie'" in capsys.readouterr().err
    assert (
        main(["train", "--data", str(train), "--model", "lstsq", "--epochs", "3", "--out", str(tmp_path)])
        == 2
    )
    assert "no option(s) epochs" in capsys.readouterr().err
    assert (
        main(["evaluate", "--model", str(tmp_path / "none"), "--data", str(test), "--out", str(tmp_path)])
        == 3
    )
    with pytest.raises(SystemExit):
        main(["train", "--data", str(train), "--model", "nope", "--out", str(tmp_path)])
