"""The error catalogue, as the CLI shows it: one line on stderr, a non-zero exit, no traceback.

Each case is one row of the README's error catalogue (bad names, bad files, bad values, bad flags).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from processes import DEADLINE_S

from mjlearn.cli import main
from mjlearn.robots import MODELS_XML


def run_cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    err = capsys.readouterr().err.strip()
    return code, err


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "crazyflie.npz"
    assert (
        main(
            [
                "collect",
                "--robot",
                "crazyflie",
                "--controller",
                "pid-noise",
                "--episodes",
                "3",
                "--steps",
                "20",
                "--out",
                str(path),
                "--no-progress",
            ]
        )
        == 0
    )
    return path


@pytest.mark.parametrize(
    "argv, gist",
    [
        (
            ("run", "--robot", "crazyfly"),
            "unknown robot 'crazyfly': expected one of crazyflie, crazyflie_real, ionocraft, ionocraft_real; "
            "did you mean 'crazyflie'?",
        ),
        (("run", "--task", "hovr"), "unknown task 'hovr'"),
        (("run", "--model", "mpl"), "did you mean 'mlp'?"),
        (("run", "--planner", "cme"), "did you mean 'cem'?"),
        (("run", "--objective", "hoover"), "did you mean 'hover'?"),
        (("run", "--explore-controller", "pid_noise"), "did you mean 'pid-noise'?"),
        (("run", "--obs", "x,z,foo"), "unknown observation variable 'foo'"),
        (("collect", "--controller", "randm", "--out", "x.npz"), "did you mean 'random'?"),
        (("rollout", "--controller", "pdi", "--seconds", "0.1"), "unknown controller 'pdi'"),
    ],
)
def test_unknown_names_list_the_known_and_suggest_the_closest(capsys, argv, gist):
    code, err = run_cli(capsys, *argv)
    assert code == 2
    assert gist in one_line(err)


@pytest.mark.parametrize(
    "argv, gist",
    [
        (("run", "--seconds", "-1"), "seconds must be a finite number > 0"),
        (("run", "--explore-steps", "0"), "explore_steps must be a whole number >= 1"),
        (("run", "--sigma", "-0.1"), "sigma must be a finite number >= 0"),
        (("run", "--planner-option", "horizon=0"), "planner horizon must be an integer >= 1"),
        (("run", "--planner-option", "samples=0"), "planner samples must be an integer >= 1"),
        (("run", "--planner-option", "horizn=5"), "unknown planner settings ['horizn']"),
        (("run", "--model-option", "epochz=5"), "has no option(s) epochz"),
        (("run", "--model-option", "epochs"), "--model-option expects KEY=VALUE"),
        (("collect", "--episodes", "0", "--out", "x.npz"), "episodes must be a whole number >= 1"),
        (("collect", "--sigma", "-1", "--out", "x.npz"), "sigma must be a finite number of newtons >= 0"),
        (("compare", "--seeds", "0"), "--seeds must be >= 1"),
        (("run", "--threads", "0"), "--threads (now --torch-threads) must be >= 1"),  # no deprecation line
    ],
)
def test_values_out_of_range_are_refused_before_any_work(capsys, argv, gist):
    code, err = run_cli(capsys, *argv)
    assert code == 2
    assert gist in one_line(err)


@pytest.mark.parametrize(
    "argv, gist",
    [
        (("run", "--seed", "abc"), "argument --seed: invalid int value: 'abc'"),
        (("run", "--no-such-flag"), "unrecognized arguments: --no-such-flag"),
        (("frobnicate",), "invalid choice: 'frobnicate'"),
        (("compare", "--backend", "dask"), "argument --backend: invalid choice: 'dask'"),
        (("compare", "--models", "mlp,,lstsq"), "a comma-separated list of names, none empty"),
    ],
)
def test_flags_that_do_not_parse(capsys, argv, gist):
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    assert exit_info.value.code == 2
    assert gist in one_line(capsys.readouterr().err)


def _broken_robots(folder: Path) -> dict[str, tuple[Path, str]]:
    """MJCF files each lacking one thing a robot needs, with the gist of the error it must get."""
    good = (MODELS_XML / "crazyflie.xml").read_text()
    variants = {
        "unparsable": (good.replace("</worldbody>", ""), "does not compile"),
        "no_free_body": (
            good.replace('<freejoint name="root"/>', "").replace('qpos="0 0 1 1 0 0 0" ', ""),
            "expected exactly one free joint",
        ),
        "three_actuators": (
            re.sub(r'\s*<motor name="thrust_4"[^>]*/>', "", re.sub(r' ctrl="[^"]*"', "", good)),
            "or on its edge",
        ),
        "rotors_on_the_axis": (  # (a file without an IMU is completed, not refused: robots.complete)
            re.sub(r'(<site name="rotor_\d") pos="[^"]*"', r'\1 pos="0 0 0"', good),
            "cannot command thrust, roll and pitch independently (no roll torque; no pitch torque)",
        ),
        "bad_control_step": (
            good.replace('name="control_timestep" data="0.02"', 'name="control_timestep" data="0.003"'),
            "is not a whole number of physics steps",
        ),
    }
    paths = {}
    for name, (text, gist) in variants.items():
        assert text != good, f"variant {name} changed nothing"
        path = folder / f"{name}.xml"
        path.write_text(text)
        (folder / "common").mkdir(exist_ok=True)
        (folder / "common" / "scene.xml").write_text((MODELS_XML / "common" / "scene.xml").read_text())
        paths[name] = (path, gist)
    return paths


def test_malformed_mjcf_names_what_is_missing(capsys, tmp_path):
    for name, (path, gist) in _broken_robots(tmp_path).items():
        code, err = run_cli(capsys, "rollout", "--robot", str(path), "--seconds", "0.1")
        assert code == 2, name
        assert gist in one_line(err), name
    code, err = run_cli(capsys, "rollout", "--robot", str(tmp_path / "missing.xml"))
    assert "does not exist" in one_line(err)


def test_bad_dataset_files(capsys, tmp_path, tiny_dataset):
    missing = tmp_path / "missing.npz"
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(tiny_dataset.read_bytes()[: tiny_dataset.stat().st_size // 2])
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip file at all")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.zeros(3))
    cases = [
        (missing, "does not exist"),
        (tmp_path, "is a folder: expected a .npz"),
        (truncated, "truncated or corrupt"),
        (garbage, "truncated or corrupt"),
        (foreign, "is not an mjlearn dataset"),
    ]
    for path, gist in cases:
        code, err = run_cli(
            capsys, "train", "--data", str(path), "--model", "lstsq", "--out", str(tmp_path / "m")
        )
        assert code == 3, path.name
        assert gist in one_line(err), path.name


def test_other_format_version_is_refused(capsys, tmp_path, tiny_dataset):
    import json
    import zipfile

    old = tmp_path / "old.npz"
    with zipfile.ZipFile(tiny_dataset) as source, zipfile.ZipFile(old, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "metadata.npy":
                meta = json.loads(str(np.load(tiny_dataset)["metadata"]))
                meta["version"] = 99
                buffer = tmp_path / "meta.npy"
                np.save(buffer, np.array(json.dumps(meta)))
                data = buffer.read_bytes()
            target.writestr(item, data)
    code, err = run_cli(capsys, "train", "--data", str(old), "--model", "lstsq", "--out", str(tmp_path / "m"))
    assert code == 3
    assert "format version 99" in one_line(err)


def test_model_for_another_robot_is_refused(capsys, tmp_path, tiny_dataset):
    model_dir = tmp_path / "model"
    assert main(["train", "--data", str(tiny_dataset), "--model", "lstsq", "--out", str(model_dir)]) == 0
    capsys.readouterr()
    other = tmp_path / "ionocraft.npz"
    assert (
        main(
            [
                "collect",
                "--robot",
                "ionocraft",
                "--episodes",
                "2",
                "--steps",
                "5",
                "--out",
                str(other),
                "--no-progress",
            ]
        )
        == 0
    )
    capsys.readouterr()
    code, err = run_cli(
        capsys, "evaluate", "--model", str(model_dir), "--data", str(other), "--out", str(tmp_path / "e")
    )
    assert code == 3
    assert "crazyflie" in one_line(err) and "ionocraft" in err
    (model_dir / "model.pt").write_bytes(b"\x00" * 100)
    code, err = run_cli(
        capsys,
        "evaluate",
        "--model",
        str(model_dir),
        "--data",
        str(tiny_dataset),
        "--out",
        str(tmp_path / "e"),
    )
    assert code == 3
    assert "model.pt" in one_line(err)


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="a GPU is present")
def test_cuda_without_a_gpu(capsys):
    code, err = run_cli(capsys, "run", "--device", "cuda")
    assert code == 4  # the machine lacks it, as it might lack ffmpeg
    assert "torch sees no CUDA GPU" in one_line(err)


@pytest.mark.parametrize(
    "argv, code, gist",
    [
        (("run", "--width", "5000", "--out", "OUT"), 2, "exceeds the model's offscreen buffer"),
        (
            ("run", "--planner-option", "samples=100000000", "--out", "OUT"),
            2,
            "planner samples = 100000000 is out of range: at most 10,000,000",
        ),
        (
            (
                "run",
                "--no-video",
                "--planner-option",
                "samples=1000000",
                "--planner-option",
                "horizon=100000",
            ),
            2,
            "planner samples x horizon = 1000000 x 100000 needs about",
        ),
        (
            ("train", "--data", "d.npz", "--model", "lstsq", "--tensorboard", "FILE", "--out", "OUT"),
            2,
            "--tensorboard: output folder",
        ),
        (("rollout", "--seed", str(2**40)), 2, "--seed must be a whole number in [0, 2147483647]"),
        (("rollout", "--seed", "-1"), 2, "--seed must be a whole number in [0, 2147483647]"),
        (
            ("evaluate", "--model", "m", "--data", "d.npz", "--seed", "-1", "--out", "OUT"),
            2,
            "--seed must be",
        ),
        (
            ("run", "--out", "OUT"),
            4,
            "video needs ffmpeg, which is not on PATH: install it (apt install ffmpeg) or pass --no-video",
        ),
        (
            ("rollout", "--video", "OUT.mp4"),
            4,
            "video needs ffmpeg, which is not on PATH: install it (apt install ffmpeg) or leave out --video",
        ),
    ],
)
def test_what_used_to_fail_late_is_checked_before_any_work(capsys, tmp_path, monkeypatch, argv, code, gist):
    if "ffmpeg" in gist:
        monkeypatch.setenv("PATH", str(tmp_path / "bin-without-ffmpeg"))
    (tmp_path / "FILE").write_text("a file where a folder is asked for")
    argv = [a.replace("OUT", str(tmp_path / "out")).replace("FILE", str(tmp_path / "FILE")) for a in argv]
    got, err = run_cli(capsys, *argv)
    assert got == code, err
    assert gist in one_line(err)
    assert [p.name for p in tmp_path.iterdir()] == ["FILE"]  # nothing explored, fitted or written


def test_a_bug_is_exit_70_with_its_traceback_not_exit_1(capsys, monkeypatch):
    import mjlearn.cli.robots

    def broken(args):
        raise TypeError("an internal mistake")

    monkeypatch.setattr(mjlearn.cli.robots, "main", broken)
    code, err = run_cli(capsys, "robots")
    assert code == 70
    assert "Traceback" in err
    assert err.splitlines()[-1] == (
        "mjlearn robots: internal error (a bug in mjlearn, please report it): TypeError: an internal mistake"
    )


def test_no_traceback_unless_debug():
    argv = [sys.executable, "-m", "mjlearn", "run", "--robot", "nosuchrobot"]
    plain = subprocess.run(argv, capture_output=True, text=True, timeout=DEADLINE_S)
    assert plain.returncode == 2
    assert plain.stderr.strip().count("\n") == 0 and "Traceback" not in plain.stderr
    debug = subprocess.run(
        argv[:3] + ["--debug"] + argv[3:], capture_output=True, text=True, timeout=DEADLINE_S
    )
    assert debug.returncode == 2 and "Traceback" in debug.stderr
