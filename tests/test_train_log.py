"""Training logs: train_log.csv beside every network model, the same epochs in TensorBoard, a progress bar."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from model_data import flight

from mjlearn.cli import main
from mjlearn.models import load_model, make_model
from mjlearn.models.train_log import TRAIN_LOG, EpochRecord, observe_training, read_train_log


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "d.npz"
    assert (
        main(
            [
                "collect",
                "--robot",
                "crazyflie",
                "--episodes",
                "12",
                "--steps",
                "20",
                "--no-progress",
                "--controller",
                "pid-noise",
                "--out",
                str(path),
            ]
        )
        == 0
    )
    return path


def test_train_writes_train_log_csv_and_the_same_scalars_for_tensorboard(data_file, tmp_path, capsys):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, board = tmp_path / "m", tmp_path / "tb"
    argv = ["train", "--data", str(data_file), "--model", "ensemble", "--epochs", "6", "--lr", "0.002"]
    assert main([*argv, "--out", str(out), "--tensorboard", str(board), "--progress"]) == 0
    captured = capsys.readouterr()
    assert "train=" in captured.err and "val=" in captured.err  # the bar shows the current losses
    assert "train_log.csv" in captured.out
    rows = read_train_log(out / TRAIN_LOG)
    fit = json.loads((out / "metrics.json").read_text())["fit"]
    assert [r.epoch for r in rows] == [1, 2, 3, 4, 5, 6]
    np.testing.assert_allclose([r.train_loss for r in rows], fit["train_loss"])
    np.testing.assert_allclose([r.val_loss for r in rows], fit["val_loss"])
    assert all(r.lr == 0.002 for r in rows)
    assert all(0 < a < b for a, b in zip([r.seconds for r in rows], [r.seconds for r in rows][1:]))
    events = EventAccumulator(str(board))
    events.Reload()
    for tag, column in (("loss/train", "train_loss"), ("loss/validation", "val_loss"), ("lr", "lr")):
        scalars = events.Scalars(tag)
        assert [s.step for s in scalars] == [1, 2, 3, 4, 5, 6]
        np.testing.assert_allclose([s.value for s in scalars], [getattr(r, column) for r in rows], rtol=1e-6)


@pytest.mark.parametrize("name", ["mlp", "ensemble", "structured"])
def test_every_network_model_writes_its_epochs_beside_the_model_file(name, tmp_path):
    data = flight("crazyflie", episodes=4, steps=20)
    train, validation = data.split((0.75, 0.25), seed=0)
    model = make_model(name, data.robot, data.variables, epochs=3)
    seen: list[EpochRecord] = []
    with observe_training(seen.append):
        history = model.fit(train, validation)
    model.save(tmp_path / "model.pt")
    rows = read_train_log(tmp_path / TRAIN_LOG)
    assert rows == seen and [r.train_loss for r in rows] == history["train_loss"]
    again = tmp_path / "again"
    again.mkdir()
    load_model(tmp_path / "model.pt").save(again / "model.pt")
    assert not (again / TRAIN_LOG).exists()  # a loaded model has no fit of its own to log


def test_without_validation_data_the_validation_column_is_empty(tmp_path):
    data = flight("crazyflie", episodes=2, steps=20)
    model = make_model("mlp", data.robot, data.variables, epochs=2)
    model.fit(data)
    model.save(tmp_path / "model.pt")
    lines = (tmp_path / TRAIN_LOG).read_text().splitlines()
    assert lines[1].split(",")[2] == ""  # epoch 1: no validation loss
    assert all(math.isnan(r.val_loss) for r in read_train_log(tmp_path / TRAIN_LOG))
    lstsq = make_model("lstsq", data.robot, data.variables)
    lstsq.fit(data)
    (tmp_path / "lstsq").mkdir()
    lstsq.save(tmp_path / "lstsq" / "model.pt")
    assert not (tmp_path / "lstsq" / TRAIN_LOG).exists()  # no epochs, no log


def test_tensorboard_missing_is_one_line_before_any_work(data_file, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if the extra were not installed
    code = main(
        [
            "train",
            "--data",
            str(data_file),
            "--model",
            "mlp",
            "--out",
            str(tmp_path / "m"),
            "--tensorboard",
            str(tmp_path / "tb"),
        ]
    )
    assert code == 2
    assert 'pip install "mjlearn[tensorboard]"' in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
