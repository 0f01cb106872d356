"""Hostile or damaged model and dataset files are refused against their own metadata before anything is
allocated, and a model or dataset made on another robot file (same name, other MJCF digest) is refused
naming both files."""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from tampering import set_key, tampered

from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.errors import DatasetError, ModelFileError
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import load_model, make_model
from mjlearn.robots import MODELS_XML, load_robot


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("files")
    data = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=10))[0]
    data.save(folder / "data.npz")
    for name, options in (("mlp", {"epochs": 2, "hidden": 8}), ("lstsq", {})):
        model = make_model(name, data.robot, data.variables, **options)
        model.fit(data)
        model.save(folder / f"{name}.pt")
    return {"data": folder / "data.npz", "mlp": folder / "mlp.pt", "lstsq": folder / "lstsq.pt"}


def _nan_weight(meta, tensors):
    name = next(k for k, v in tensors.items() if v.is_floating_point() and v.numel() > 1)
    tensors[name] = tensors[name].clone().fill_(float("nan"))


@pytest.mark.parametrize(
    "model, change, gist",
    [
        ("mlp", lambda meta, tensors: meta.pop("robot"), "model metadata lacks 'robot'"),
        ("mlp", set_key("variables", "x"), "'variables' has the wrong type (expected list)"),
        ("mlp", set_key("seed", "abc"), "'seed' has the wrong type (expected int)"),
        ("lstsq", set_key("variables", [f"v{i}" for i in range(1000)]), "must be 1..256 distinct names"),
        ("mlp", lambda meta, tensors: meta["config"].update(hidden=60_000), "but the file stores"),
        (
            "mlp",
            lambda meta, tensors: meta["config"].update(hidden=10**6),
            "hidden = 1000000 is out of range",
        ),
        ("mlp", lambda meta, tensors: meta["config"].update(epochs=-1), "its model config is not valid"),
        ("mlp", _nan_weight, "holds NaN or inf values"),
        ("lstsq", _nan_weight, "holds NaN or inf values"),
    ],
)
def test_hostile_model_files_are_refused_in_one_line(files, tmp_path, capsys, model, change, gist):
    path = tampered(files[model], tmp_path / "model.pt", change)
    with pytest.raises(ModelFileError, match=gist.replace("(", r"\(").replace(")", r"\)")):
        load_model(path)
    code = main(
        ["evaluate", "--model", str(path), "--data", str(files["data"]), "--out", str(tmp_path / "e")]
    )
    err = capsys.readouterr().err
    assert code == 3 and gist in err and "Traceback" not in err


def _rewrite(source: Path, target: Path, arrays: dict | None = None, header: dict | None = None) -> Path:
    """A copy of a dataset with some arrays replaced, or one array's .npy header rewritten."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            name = Path(info.filename).stem
            data = old.read(info)
            if arrays and name in arrays:
                buffer = io.BytesIO()
                np.save(buffer, arrays[name])
                data = buffer.getvalue()
            if header and name in header:
                stream = io.BytesIO(data)
                np.lib.format.read_magic(stream)
                _, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
                body = data[stream.tell() :]
                buffer = io.BytesIO()
                np.lib.format.write_array_header_1_0(
                    buffer, {"shape": header[name], "fortran_order": fortran, "descr": dtype.str}
                )
                data = buffer.getvalue() + body
            new.writestr(info.filename, data)
    return target


def _meta(source: Path, **changes) -> dict:
    meta = json.loads(str(np.load(source)["metadata"]))
    return {"metadata": np.array(json.dumps({**meta, **changes}))}


@pytest.mark.parametrize(
    "tamper, gist",
    [
        (lambda d: {"header": {"states": (10**11, 12)}}, "claims shape (100000000000, 12)"),
        (lambda d: {"arrays": {"states": np.full((33, 12), "a")}}, "array 'states' holds <U1"),
        (lambda d: {"arrays": {"lengths": np.array([10.0, 10.0, 10.0])}}, "array 'lengths' holds float64"),
        (lambda d: {"arrays": {"actions": np.zeros((31, 4))}}, "array shapes do not fit together"),
        # a fifth column on a four-rotor dataset: any width is a shape, but not the one its metadata names
        (lambda d: {"arrays": {"actions": np.zeros((30, 5))}}, "one column per named action"),
        (lambda d: {"arrays": _meta(d, robot=5)}, "metadata 'robot' has the wrong type"),
        (lambda d: {"arrays": _meta(d, control_dt="fast")}, "metadata 'control_dt' has the wrong type"),
        (
            lambda d: {"arrays": _meta(d, variables=list(range(12)))},
            "metadata 'variables' must be a list of names",
        ),
        (
            lambda d: {"arrays": _meta(d, variables=["x"], units=["m"])},
            "names 1 observation variables for 12",
        ),
    ],
)
def test_hostile_datasets_are_refused_before_anything_is_allocated(files, tmp_path, capsys, tamper, gist):
    path = _rewrite(files["data"], tmp_path / "bad.npz", **tamper(files["data"]))
    with pytest.raises(DatasetError, match=gist.replace("(", r"\(").replace(")", r"\)")):
        Dataset.load(path)
    code = main(["train", "--data", str(path), "--model", "lstsq", "--out", str(tmp_path / "m")])
    err = capsys.readouterr().err
    assert code == 3 and gist in err and "Traceback" not in err


def _robot_copy(folder: Path, edit=lambda text: text) -> Path:
    """models_xml/crazyflie.xml copied elsewhere under the same name (edited), with its includes."""
    folder.mkdir()
    shutil.copytree(MODELS_XML / "common", folder / "common")
    path = folder / "crazyflie.xml"
    path.write_text(edit((MODELS_XML / "crazyflie.xml").read_text()))
    return path


def test_data_from_another_robot_file_of_the_same_name_is_refused_naming_both(files, tmp_path, capsys):
    heavier = _robot_copy(tmp_path / "elsewhere", lambda t: t.replace('mass="0.027"', 'mass="0.030"', 1))
    assert (
        load_robot(heavier).name == "crazyflie"
        and load_robot(heavier).digest != load_robot("crazyflie").digest
    )
    other = collect(CollectConfig(robot=str(heavier), controller="pid-noise", episodes=2, steps=10))[0]
    other.save(tmp_path / "other.npz")
    code = main(
        [
            "evaluate",
            "--model",
            str(files["mlp"]),
            "--data",
            str(tmp_path / "other.npz"),
            "--out",
            str(tmp_path / "e"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    assert str(MODELS_XML / "crazyflie.xml") in err and str(heavier) in err and "MJCF digest" in err
    with pytest.raises(DatasetError, match="describe different robots"):
        Dataset.load(tmp_path / "other.npz", robot=load_robot("crazyflie").identity)
    model = make_model("lstsq", other.robot, other.variables)
    model.fit(other)
    model.save(tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="describe different robots"):
        load_model(tmp_path / "other.pt", robot=load_robot("crazyflie").identity)


def test_the_same_robot_written_differently_is_the_same_robot(files, tmp_path):
    same = _robot_copy(tmp_path / "copy", lambda t: "<!-- reformatted -->\n" + t.replace("  ", " "))
    data = collect(CollectConfig(robot=str(same), controller="pid-noise", episodes=2, steps=10))[0]
    data.save(tmp_path / "same.npz")
    assert Dataset.load(tmp_path / "same.npz", robot=load_robot("crazyflie").identity).n_episodes == 2
    assert load_model(files["mlp"], robot=load_robot(same).identity).robot == "crazyflie"
