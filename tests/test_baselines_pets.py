"""scripts/pets.py, mbrl-lib's PETS as a client of the Norm id: bad input exits 2 before any work; a tiny
run (one seed, one short flight) writes the row scripts/sample_efficiency.py reads, its transitions the
exploration's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mjlearn.data.dataset import Dataset

pytest.importorskip(
    "mbrl", reason="mbrl-lib is not installed (docs/clients.md: pip install --no-deps mbrl==0.2.0)"
)

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "pets.py"


def pets(*args: str, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout
    )


def test_bad_input_exits_2_before_any_work(tmp_path):
    for args, message in ((["--robot", "nope"], "nope"), (["--particles", "7"], "multiple of 5")):
        result = pets(*args, "--out", str(tmp_path / "out"))
        assert result.returncode == 2 and message in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_tiny_run_writes_the_curves_row(tmp_path):
    args = ["--seeds", "1000-1000", "--population", "10", "--iterations", "1", "--particles", "5"]
    args += ["--epochs", "1", "--eval-episodes", "1", "--seconds", "0.1", "--out", str(tmp_path)]
    result = pets(*args, timeout=600)
    assert result.returncode == 0, result.stderr
    record = json.loads((tmp_path / "seed1000.json").read_text())
    row = json.loads((tmp_path / "results.json").read_text())["rows"][0]
    explored = Dataset.load(tmp_path / "seed1000" / "data.npz")  # the run's exploration, as mjlearn run's
    assert record["transitions"] == explored.n_transitions > 0
    assert row["n"] == 1 and row["success"] in (0, 1) and len(record["flights"]) == 1
    assert 0 < record["flights"][0]["seconds_aloft"] <= 0.1 + 1e-9
