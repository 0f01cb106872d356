"""`mjlearn run` says when its MPC decided slower than the robot's control period."""

from __future__ import annotations

import json

from mjlearn.cli import main
from mjlearn.cli.run import slower_than_real_time


def test_the_warning_reads_the_flights_realtime_factor():
    def mpc(ms: float, factor: float | None) -> dict:
        return {"mpc_ms_median": ms, "decision_ms_median": ms, "realtime_factor": factor}

    assert slower_than_real_time(mpc(0.5, 2.0), control_dt=1e-3) == ""
    warning = slower_than_real_time(mpc(4.0, 0.25), control_dt=1e-3)
    assert "MPC slower than real time: 4.00 ms" in warning and "realtime_factor 0.25" in warning
    assert "1 ms control period" in warning
    assert slower_than_real_time(mpc(30.0, 1.2), 20e-3) == ""
    assert slower_than_real_time(mpc(0.0, None), 20e-3) == ""  # no decision measured
    policy = {"decision_ms_median": 2.0, "realtime_factor": 0.5}  # no MPC flew
    assert "controller slower than real time" in slower_than_real_time(policy, 1e-3)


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
