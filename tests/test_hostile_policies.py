"""Hostile or damaged policy files are validated like model files, before anything is built: metadata
keys, types and sizes against the tensors stored, tensors of float32/float64 only and finite, the robot
a name (never a path to load); pickled code is refused in mjlearn's own words. Model files refuse the
same tensor kinds."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tampering import set_key, tampered

from mjlearn.cli import main
from mjlearn.controllers.policy import Policy, PolicyConfig
from mjlearn.controllers.policy_file import load_policy, save_policy
from mjlearn.errors import ModelFileError, PolicyFileError
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import load_model, make_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES

PAYLOAD_MARK = "mjlearn-test-payload-ran"  # what the pickled payload would print, had it run


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("policies")
    policy = Policy(load_robot("crazyflie"), STATE_NAMES, PolicyConfig(hidden=8, layers=2))
    data = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=2, steps=10))[0]
    model = make_model("lstsq", data.robot, data.variables)
    model.fit(data)
    return {
        "policy": save_policy(policy, folder / "policy.pt"),
        "model": model.save(folder / "model.pt"),
        "data": data.save(folder / "data.npz"),
    }


def _as(dtype):
    def change(meta, tensors):
        name = next(k for k, v in tensors.items() if v.numel() > 1)
        tensors[name] = tensors[name].to(dtype)

    return change


def _nan(meta, tensors):
    name = next(k for k, v in tensors.items() if v.numel() > 1)
    tensors[name] = tensors[name].clone().fill_(float("nan"))


class _Payload:
    def __reduce__(self):
        return (print, (PAYLOAD_MARK,))


TENSOR_CASES = [
    (_nan, "holds NaN or inf values"),
    (_as(torch.int64), "is int64: mjlearn stores parameters as float32 or float64 only"),
    (_as(torch.float16), "is float16: mjlearn stores parameters as float32 or float64 only"),
    (_as(torch.complex128), "is complex128: mjlearn stores parameters as float32 or float64 only"),
    (set_key("robot", "../../models_xml/crazyflie.xml"), "'robot' must be a robot's name"),
]


@pytest.mark.parametrize(
    "change, gist",
    [
        *TENSOR_CASES,
        (lambda meta, tensors: meta["config"].update(hidden=20_000, layers=4), "but the file stores"),
        (
            lambda meta, tensors: meta["config"].update(hidden=10**9),
            "policy hidden = 1000000000 is out of range",
        ),
        (lambda meta, tensors: meta.pop("kind"), "policy metadata lacks 'kind'"),
        (set_key("seed", "abc"), "'seed' has the wrong type (expected int)"),
        (set_key("target", [0.0, float("nan"), 1.0]), "'target' must be 3 finite numbers"),
        (set_key("variables", ["x"] * 300), "must be 1..256 distinct names"),
        (set_key("robot", "my_quad"), "which is not one mjlearn ships"),
        (set_key("observation", "imu"), "does not give the variables it names"),
        (lambda meta, tensors: meta["mjcf"].pop("sha256"), "'mjcf' must name the MJCF's file and sha256"),
        (set_key("reference_steps", ["5"]), "'reference_steps' must be whole numbers"),
        (set_key("reference_steps", [0]), "reference_steps must be increasing whole numbers >= 1"),
        (set_key("reference_steps", [5, 10]), "describes 18 input features"),  # 6 more than its weights
    ],
)
def test_hostile_policy_files_are_refused_in_one_line(files, tmp_path, capsys, change, gist):
    path = tampered(files["policy"], tmp_path / "policy.pt", change)
    with pytest.raises(PolicyFileError, match=gist.replace("(", r"\(").replace(")", r"\)")):
        load_policy(path)
    code = main(["rollout", "--controller", "policy", "--policy", str(path), "--seconds", "0.1"])
    err = capsys.readouterr().err.strip()
    assert code == 3 and gist in err and "Traceback" not in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("change, gist", TENSOR_CASES)
def test_model_files_refuse_the_same_tensors(files, tmp_path, change, gist):
    path = tampered(files["model"], tmp_path / "model.pt", change)
    with pytest.raises(ModelFileError, match=gist.replace("(", r"\(").replace(")", r"\)")):
        load_model(path)


@pytest.mark.parametrize("kind", ["policy", "model"])
def test_pickled_code_is_refused_in_our_words_and_never_run(files, tmp_path, capsys, kind):
    payload = torch.load(files[kind], weights_only=True)
    payload["extra"] = _Payload()
    path = tmp_path / f"{kind}.pt"
    torch.save(payload, path)
    argv = {
        "policy": ["rollout", "--controller", "policy", "--policy", str(path), "--seconds", "0.1"],
        "model": [
            "evaluate",
            "--model",
            str(path),
            "--data",
            str(files["data"]),
            "--out",
            str(tmp_path / "e"),
        ],
    }[kind]
    code = main(argv)
    captured = capsys.readouterr()
    line = captured.err.strip()
    assert code == 3 and len(line.splitlines()) == 1 and PAYLOAD_MARK not in captured.out
    assert f"{kind}.pt holds pickled Python objects" in line and "code that mjlearn will not run" in line
    assert "weights_only" not in line and "Traceback" not in line


def test_a_policy_claiming_a_huge_network_is_refused_before_it_is_allocated(files, tmp_path):
    """20000 x 4 hidden float64 units are 3.2 GB: refused from the 9 KB file's own tensors, while the
    refusing process stays far below that (its peak RSS, as the kernel reports it for that child)."""
    change = lambda meta, tensors: meta["config"].update(hidden=20_000, layers=4)  # noqa: E731
    path = tampered(files["policy"], tmp_path / "policy.pt", change)
    argv = [sys.executable, "-m", "mjlearn", "rollout", "--controller", "policy", "--policy", str(path)]
    with open(tmp_path / "err.txt", "w") as err:
        pid = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err).pid
        _, status, usage = os.wait4(pid, 0)  # that child's own rusage (not every child's, as getrusage)
    assert os.waitstatus_to_exitcode(status) == 3
    message = (tmp_path / "err.txt").read_text()
    assert "but the file stores" in message
    claimed = float(re.search(r"network of ([0-9.]+) MiB", message).group(1)) * 2**20
    # building the claimed network alone would take `claimed` bytes; the refusing process (imports,
    # torch and MuJoCo included) peaks below a quarter of that (ru_maxrss is in KiB on Linux)
    assert usage.ru_maxrss * 1024 < claimed / 4, (usage.ru_maxrss, claimed)
