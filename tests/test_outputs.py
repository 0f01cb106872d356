"""Outputs: written only over regular files, OS errors in one line (exit 4), strict JSON, one file
mode, and no stale temporaries left by killed writers."""

from __future__ import annotations

import json
import math
import os
import resource
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from processes import DEADLINE_S, Child, stderr_lines

from mjlearn.cli import main
from mjlearn.core.fileio import NONFINITE_KEY, atomic_write, dumps, is_partial, write_json
from mjlearn.errors import EnvironmentIOError, OutputPathError


def one_line(err: str) -> str:
    lines = stderr_lines(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _special(kind: str, path: Path) -> Path:
    """Something other than a regular file under `path`."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "symlink":
        (path.parent / "elsewhere.txt").write_text("not yours to replace")
        path.symlink_to(path.parent / "elsewhere.txt")
    elif kind == "folder":
        path.mkdir()
    elif kind == "device":
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a private /dev/null
    return path


def _same_kind(path: Path, kind: str) -> bool:
    mode = os.lstat(path).st_mode
    return {
        "fifo": stat.S_ISFIFO,
        "symlink": stat.S_ISLNK,
        "folder": stat.S_ISDIR,
        "device": stat.S_ISCHR,
    }[kind](mode)


FILE_OUTPUTS = {  # verb argv with the output file last
    "collect": [
        "collect",
        "--robot",
        "crazyflie",
        "--episodes",
        "1",
        "--steps",
        "5",
        "--no-progress",
        "--out",
    ],
    "rollout": ["rollout", "--robot", "crazyflie", "--seconds", "0.1", "--video"],
    "bench": ["bench", "--quick", "--only", "render_fps", "--out"],
}


@pytest.mark.parametrize("kind", ["fifo", "symlink", "device", "folder"])
@pytest.mark.parametrize("verb", list(FILE_OUTPUTS))
def test_an_output_file_over_anything_but_a_regular_file_is_refused_up_front(capsys, tmp_path, verb, kind):
    target = _special(kind, tmp_path / ("out.mp4" if verb == "rollout" else "out.npz"))
    code = main([*FILE_OUTPUTS[verb], str(target)])
    err = capsys.readouterr().err
    assert code == 2, err
    line = one_line(err)
    assert str(target) in line and "mjlearn writes only over regular files" in line
    assert _same_kind(target, kind)  # untouched


@pytest.mark.parametrize("kind", ["fifo", "symlink", "device"])
def test_a_run_folder_holding_a_special_file_is_refused_before_any_work(capsys, tmp_path, kind):
    out = tmp_path / "run"
    out.mkdir()
    _special(kind, out / "metrics.json")
    argv = ["run", "--robot", "crazyflie", "--seconds", "0.2", "--explore-episodes", "2", "--model", "lstsq"]
    code = main([*argv, "--no-video", "--out", str(out)])
    assert code == 2
    assert "metrics.json" in one_line(capsys.readouterr().err)
    assert sorted(os.listdir(out)) == ["elsewhere.txt", "metrics.json"][(kind != "symlink") :]


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--robot", "crazyflie", "--no-video", "--out"],
        ["train", "--data", "d.npz", "--model", "lstsq", "--out"],
        ["evaluate", "--model", "m", "--data", "d.npz", "--out"],
        ["compare", "--robots", "crazyflie", "--models", "lstsq", "--out"],
        ["sweep", "--quick", "--out"],
    ],
    ids=lambda argv: argv[0],
)
def test_an_output_folder_that_is_a_file_is_refused_up_front(capsys, tmp_path, argv):
    target = tmp_path / "taken"
    target.write_text("a file, not a folder")
    code = main([*argv, str(target)])
    assert code == 2
    assert f"output folder {str(target)!r} is a file, not a folder" in one_line(capsys.readouterr().err)
    assert target.read_text() == "a file, not a folder"


def _read_only_folder() -> Path | None:
    for candidate in ("/sys", "/proc/sys"):
        try:
            if os.statvfs(candidate).f_flag & os.ST_RDONLY:
                return Path(candidate)
        except OSError:
            continue
    return None


@pytest.mark.skipif(_read_only_folder() is None, reason="no read-only file system to write into")
def test_a_read_only_target_is_refused_up_front_with_exit_4(capsys):
    target = _read_only_folder() / "mjlearn-test" / "data.npz"
    code = main(["collect", "--robot", "crazyflie", "--episodes", "1", "--no-progress", "--out", str(target)])
    assert code == 4
    assert "read-only file system" in one_line(capsys.readouterr().err)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_a_folder_without_write_permission_is_refused_up_front_with_exit_4(capsys, tmp_path):
    folder = tmp_path / "locked"
    folder.mkdir(mode=0o555)
    code = main(["collect", "--robot", "crazyflie", "--episodes", "1", "--out", str(folder / "d.npz")])
    assert code == 4
    assert "permission denied" in one_line(capsys.readouterr().err)


def _small_file_limit() -> None:
    """In the child: writes beyond 20 kB fail with EFBIG, as a disk that fills up would (ENOSPC)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, resource.RLIM_INFINITY))


def test_a_write_that_fails_late_names_the_path_and_the_reason_with_exit_4(tmp_path):
    out = tmp_path / "data.npz"
    argv = [sys.executable, "-m", "mjlearn", "collect", "--robot", "crazyflie", "--episodes", "20"]
    done = subprocess.run(
        [*argv, "--no-progress", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        preexec_fn=_small_file_limit,
    )
    assert done.returncode == 4, done.stderr
    line = one_line(done.stderr)
    assert f"cannot write {str(out)!r}: File too large (EFBIG)" in line
    assert os.listdir(tmp_path) == []  # no partial file, nothing under the final name


@pytest.mark.parametrize(
    "value, keys",
    [
        ({"a": float("nan")}, ["a"]),
        ({"a": float("inf"), "b": -math.inf}, ["a", "b"]),
        ({"fit": {"val_loss": np.float32("nan")}}, ["fit.val_loss"]),
        ({"rounds": [{"pos": 1.0}, {"pos": np.float64("inf")}]}, ["rounds[1].pos"]),
        ({"x": np.array([1.0, np.nan])}, ["x[1]"]),
    ],
)
def test_json_is_strict_nan_and_inf_become_null_with_a_note(tmp_path, value, keys):
    path = tmp_path / "m.json"
    write_json(path, value)

    def refuse(token):
        raise AssertionError(f"bare {token} in JSON")

    data = json.loads(path.read_text(), parse_constant=refuse)
    assert data[NONFINITE_KEY] == keys
    assert "NaN" not in dumps(value) and "Infinity" not in dumps(value)


def test_every_output_of_a_run_has_the_same_mode(tmp_path, capsys):
    out = tmp_path / "run"
    argv = [
        "run",
        "--robot",
        "crazyflie",
        "--seconds",
        "0.2",
        "--explore-episodes",
        "2",
        "--eval-episodes",
        "1",
    ]
    assert main([*argv, "--model", "lstsq", "--out", str(out)]) == 0, capsys.readouterr().err
    modes = {name: stat.S_IMODE(os.stat(out / name).st_mode) for name in os.listdir(out)}
    assert "flight.mp4" in modes
    assert len(set(modes.values())) == 1, modes


WRITER = """
import sys, time
from mjlearn.core.fileio import atomic_write
with atomic_write(sys.argv[1]) as handle:
    handle.write(b"half")
    handle.flush()
    print("writing", flush=True)
    time.sleep(3600)
"""


def test_a_killed_writers_temporary_is_removed_by_the_next_write_a_live_ones_kept(tmp_path):
    killed = Child([sys.executable, "-c", WRITER, str(tmp_path / "data.npz")])
    live = Child([sys.executable, "-c", WRITER, str(tmp_path / "model.pt")])
    for child in (killed, live):
        child.wait_for(lambda child=child: "writing" in child.stdout, "the write under way")
    killed.interrupt(signal.SIGKILL)
    killed.finish()
    before = sorted(n for n in os.listdir(tmp_path) if is_partial(n))
    assert len(before) == 2
    write_json(tmp_path / "config.json", {"next": "run"})
    after = sorted(n for n in os.listdir(tmp_path) if is_partial(n))
    live.kill()
    assert after == [n for n in before if n.startswith(".model.pt.")]  # the live writer's is kept
    assert sorted(n for n in os.listdir(tmp_path) if not is_partial(n)) == ["config.json"]


def test_writing_over_something_else_raises_clear_errors(tmp_path):
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(OutputPathError, match="is a FIFO"), atomic_write(tmp_path / "pipe") as handle:
        handle.write(b"x")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputPathError, match="is not a folder"), atomic_write(tmp_path / "file" / "y"):
        pass
    assert issubclass(OutputPathError, Exception) and EnvironmentIOError.exit_code == 4
