"""`mjlearn run` says when its MPC decided slower than the robot's control period."""

from __future__ import annotations

import json

from mjlearn.cli import main
from mjlearn.cli.run import slower_than_real_time


def test_the_warning_reads_the_realtime_factor_or_the_median_decision_time():
    assert slower_than_real_time({"mpc_ms_median": 0.5}, control_dt=1e-3) == ""
    warning = slower_than_real_time({"mpc_ms_median": 4.0}, control_dt=1e-3)
    assert "slower than real time" in warning and "realtime_factor 0.25" in warning and "1 ms" in warning
    assert "realtime_factor 0.50" in slower_than_real_time(
        {"mpc_ms_median": 4.0, "realtime_factor": 0.5}, 1e-3
    )
    assert slower_than_real_time({"mpc_ms_median": 30.0, "realtime_factor": 1.2}, 20e-3) == ""


def test_an_oracle_flight_of_the_ionocraft_warns_in_its_summary_line(tmp_path, capsys):
    """The oracle integrates 10 physics steps per candidate step: far slower than the 1 ms period."""
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "--robot",
            "ionocraft",
            "--model",
            "oracle",
            "--seconds",
            "0.01",
            "--no-video",
            "--out",
            str(out),
        ]
    )
    summary = capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert code in (0, 1) and summary.startswith(("SUCCESS", "FAILED"))
    assert metrics["mpc_ms_median"] > 1.0  # the premise: slower than the control period
    assert "WARNING: MPC slower than real time" in summary
