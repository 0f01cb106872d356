"""mjlearn import: real logs (lambert-sas) into datasets, checked on logs written from known flights.

The simulated Crazyflie log is the MJCF robot's own flights written as the real log is written, so
the imported episodes must reproduce the simulated IMU readings and the physics model must predict
them exactly: that ties together the units, the pitch sign, the motor layout and Förster's map.
The shared real file, when MJLEARN_REAL_CRAZYFLIE points at it, is checked against what its README
and the importer's decisions say about it.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from lambert_logs import crazyflie_log, header, ionocraft_log
from model_data import one_torch_thread  # noqa: F401  (one torch thread: the cores are shared)

from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.data.importers import import_log
from mjlearn.data.log_import import ImportOptions
from mjlearn.errors import ConfigError, LogFileError
from mjlearn.evaluation import one_step
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import make_model

REAL = os.environ.get(
    "MJLEARN_REAL_CRAZYFLIE"
)  # path of the shared Crazyflie log (crazyflie_lambert_sas.csv)


@pytest.fixture(scope="module")
def cf_log(tmp_path_factory) -> Path:
    return crazyflie_log(tmp_path_factory.mktemp("logs") / "cf.csv", flights=3, steps=12, trimmed=(5,))


def read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def edited(path: Path, out: Path, change) -> Path:
    """A copy of a log with `change(header, rows)` applied."""
    names, rows = read_rows(path)
    names, rows = change(names, rows)
    with open(out, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        writer.writerows(rows)
    return out


def test_simulated_flights_come_back_as_episodes_in_mjlearn_units(cf_log):
    data, report = import_log(cf_log, "lambert-sas", ImportOptions(robot="crazyflie"))
    # three flights; the trimmed row splits the first into two continuous runs
    assert (report.flights, report.episodes, data.n_flights) == (3, 4, 3)
    assert report.episode_ends == {"row_index_jump": 1, "new_flight": 2, "end_of_log": 1}
    # the flight clock starts at 0 in every simulated flight: every row is airborne
    assert report.airborne_seconds == pytest.approx(report.seconds) and "s of it airborne" in report.summary()
    assert data.n_transitions == 3 * 12 - 1 and data.lengths.tolist()[:2] == [5, 6]
    assert data.variables == ("gx", "gy", "gz", "roll", "pitch", "yaw", "ax", "ay", "az")
    assert data.meta.units == ("rad/s",) * 3 + ("rad",) * 3 + ("m/s^2",) * 3
    assert data.states.shape == (data.observations.shape[0], 0) and data.meta.state_variables == ()
    # the same flights as simulated: IMU readings in rad, rad/s, m/s^2, pitch in the right-handed sense
    sim = collect(CollectConfig(robot="crazyflie", controller="pid-noise", episodes=3, steps=12, obs="imu"))[
        0
    ]
    _, truth, thrusts = sim.episode(1)
    _, imported, pwm = data.episode(2)
    order = [sim.variables.index(v) for v in data.variables]
    np.testing.assert_allclose(imported, truth[:, order], atol=1e-9)
    assert data.meta.action_unit == "pwm" and data.meta.action_range == (0.0, 65535.0)
    assert data.meta.action_names == ("u1", "u2", "u3", "u4") and pwm.min() > 1000
    # channels: vbat in volts; dt and airborne are constant here, so dropped with a note
    assert data.meta.channels == ("vbat",) and data.meta.channel_units == ("V",)
    np.testing.assert_allclose(data.episode_channels(0)[:2, 0], [4.0, 3.998])
    assert "dt" in report.columns_dropped and "airborne" in report.columns_dropped
    assert any(n.startswith("dropped dt: constant 0.02 s") for n in report.notes)
    assert data.meta.control_dt == pytest.approx(sim.meta.control_dt)
    # checks: _1fx chains, the attitude moves with the gyro, nothing disagrees
    assert report.checks["dx_disagrees_rows"] == 0 and report.checks["next_state"] == "_1fx"
    assert all(0.8 < s < 1.25 for s in report.checks["angle_rate_over_gyro"].values())


def test_physics_model_reproduces_the_simulated_log_exactly(cf_log):
    data, _ = import_log(cf_log, "lambert-sas", ImportOptions())
    model = make_model("physics", "crazyflie", data.variables)
    model.fit(data)
    nmse = one_step(model, data)["nmse"]
    informative = {v: e for v, e in nmse.items() if e is not None}
    assert set(informative) >= {"gx", "gy", "gz", "roll", "pitch", "yaw", "az"}
    assert max(informative.values()) < 1e-12, nmse


def test_metadata_records_source_hash_and_options_and_survives_the_file(cf_log, tmp_path):
    data, report = import_log(cf_log, "lambert-sas", ImportOptions(dt=0.025))
    path = data.save(tmp_path / "real.npz")
    back = Dataset.load(path)
    meta = back.meta
    assert meta.source_file == "cf.csv" and meta.source_format == "lambert-sas"
    assert meta.source_sha256 == hashlib.sha256(cf_log.read_bytes()).hexdigest()
    assert meta.import_options["dt"] == 0.025 and meta.import_options["negate"] == ["pitch"]
    assert meta.import_options["accel_units"] == "m/s2" and meta.control_dt == 0.025
    assert meta.import_report["dt_source"] == "--dt" and meta.flights == data.meta.flights
    np.testing.assert_array_equal(back.channels, data.channels)
    assert report.summary().startswith(
        "cf.csv (lambert-sas, crazyflie): 3 flights, 4 episodes, 35 transitions"
    )


def test_split_keeps_every_flight_whole(cf_log):
    data, _ = import_log(cf_log, "lambert-sas", ImportOptions())
    parts = data.split((0.34, 0.33, 0.33), seed=1)
    flights = [set(p.meta.flights) for p in parts]
    assert all(len(f) == 1 for f in flights) and set.union(*flights) == {0, 1, 2}
    assert sum(p.n_episodes for p in parts) == data.n_episodes  # the split flight's two runs stay together


def test_ionocraft_style_log_reads_with_dt_and_accel_units(tmp_path):
    log = ionocraft_log(tmp_path / "iono.csv", steps=30)
    with pytest.raises(ConfigError, match="--dt"):
        import_log(log, "lambert-sas", ImportOptions(robot="ionocraft"))
    data, report = import_log(log, "lambert-sas", ImportOptions(robot="ionocraft", dt=0.001))
    assert data.variables == ("roll", "pitch", "yaw", "ax", "ay", "az")  # the all-zero gyro is dropped
    assert {"gx", "gy", "gz"} <= set(report.columns_dropped)
    assert data.meta.channels == () and data.meta.action_range == (0.0, 3000.0)
    assert data.n_episodes == data.n_flights == 2  # no flight clock: each continuous run is a flight
    assert data.meta.import_options["accel_units"] == "g" and data.meta.import_options["negate"] == ["az"]
    az = data.observations[:, data.variables.index("az")]
    assert np.median(az) == pytest.approx(9.80665, abs=0.3)  # the format's Ionocraft: g, z down
    assert not any("median az" in n for n in report.notes)
    as_logged, report = import_log(
        log, "lambert-sas", ImportOptions(robot="ionocraft", dt=0.001, accel_units="m/s2", negate=())
    )
    assert np.median(as_logged.observations[:, -1]) == pytest.approx(-1.0, abs=0.03)  # the log's numbers
    assert any("median az is -1" in n for n in report.notes)


def test_the_summary_tells_the_logged_time_from_the_airborne_time(cf_log, tmp_path):
    def grounded(names, rows):  # the flight clock reads -1 (on the ground) in the first three rows
        for row in rows[:3]:
            row[names.index("flight times")] = "-1"
        return names, rows

    _, report = import_log(edited(cf_log, tmp_path / "ground.csv", grounded), "lambert-sas", ImportOptions())
    step = report.dt_spread["median"]
    assert report.airborne_seconds == pytest.approx(report.seconds - 3 * step, rel=1e-6)
    assert (
        f"{report.seconds:.4g} s logged ({report.airborne_seconds:.4g} s of it airborne)" in report.summary()
    )


def test_a_realistic_variant_imports_as_its_airframe(cf_log):
    ideal, _ = import_log(cf_log, "lambert-sas", ImportOptions(robot="crazyflie"))
    real, _ = import_log(cf_log, "lambert-sas", ImportOptions(robot="crazyflie_real"))
    assert real.meta.robot == "crazyflie_real" and real.meta.action_range == ideal.meta.action_range
    np.testing.assert_array_equal(real.observations, ideal.observations)  # the pitch negated alike


def test_unit_mistakes_are_imported_with_a_note_saying_what_to_check(cf_log):
    _, report = import_log(cf_log, "lambert-sas", ImportOptions())
    assert not any("--accel-units" in n or "--dt is in seconds" in n for n in report.notes)
    _, report = import_log(cf_log, "lambert-sas", ImportOptions(accel_units="g"))  # the log is in m/s^2
    assert any("far from g" in n and "check --accel-units" in n for n in report.notes), report.notes
    _, report = import_log(cf_log, "lambert-sas", ImportOptions(dt=20.0))  # 20 ms given as 20 (s)
    assert any("--dt 20 s is" in n and "--dt is in seconds" in n for n in report.notes), report.notes


def test_bad_rows_are_skipped_and_counted_or_refused_by_line(cf_log, tmp_path):
    def blank(names, rows):
        rows[3][names.index("pitch_0tx")] = ""
        rows[7][names.index("vbat")] = "nan"
        return names, rows

    log = edited(cf_log, tmp_path / "holes.csv", blank)
    data, report = import_log(log, "lambert-sas", ImportOptions())
    assert report.rows_dropped == {
        "with empty or non-numeric cells": 2,
        "with values not finite in mjlearn's units": 0,
    }
    assert data.n_transitions == 33
    assert report.episode_ends["bad_row"] == 2
    with pytest.raises(LogFileError, match=r"line 5: empty or non-numeric cell in column 'pitch_0tx'"):
        import_log(log, "lambert-sas", ImportOptions(bad_rows="error"))


def test_channels_of_a_log_feed_a_model(cf_log):
    data, _ = import_log(cf_log, "lambert-sas", ImportOptions())
    model = make_model("lstsq", "crazyflie", data.variables, channels=("vbat",))
    model.fit(data)
    assert model.B.shape == (9, 5) and model.action_unit == "pwm"
    x, u = torch.as_tensor(data.observations[:2]), torch.as_tensor(data.actions[:2])
    given = model.predict(x, u, channels=torch.tensor([[4.0], [4.0]], dtype=torch.float64))
    default = model.predict(x, u)  # unmeasured channels sit at their training median
    assert not torch.equal(given, default)
    assert torch.allclose(default, model.predict(x, u, channels=model.channel_defaults.expand(2, 1)))


# -- the CLI: one line, exit 3 for bad files, 2 for bad options, nothing left behind ------------------
def run_import(capsys, log: Path, out: Path, *flags: str) -> tuple[int, str, str]:
    code = main(["import", "--format", "lambert-sas", str(log), "--out", str(out), *flags])
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip()


def test_cli_prints_the_summary_and_notes_and_writes_the_dataset(cf_log, tmp_path, capsys):
    out = tmp_path / "real.npz"
    code, printed, err = run_import(capsys, cf_log, out, "--robot", "crazyflie")
    assert code == 0, err
    lines = printed.splitlines()
    assert lines[0].startswith(
        "cf.csv (lambert-sas, crazyflie): 3 flights, 4 episodes, 35 transitions, 0.7 s"
    )
    assert "control period 20.0 ms (timestamps; steps median 20.0 ms" in lines[0]
    assert lines[0].endswith("0 of 35 rows dropped")
    assert any(line.startswith("note: dropped dt") for line in lines) and lines[-1] == f"wrote {out}"
    assert Dataset.load(out).n_transitions == 35


def _swap_columns(names, rows):
    names = [n.replace("timesteps", "dt_ms") for n in names]
    return names, rows


def _backwards(names, rows):
    i = names.index("flight times")
    rows[8][i] = str(float(rows[7][i]) - 5.0)
    return names, rows


def _too_high(names, rows):
    rows[2][names.index("m3pwm_0tu")] = "70000"
    return names, rows


def _no_pitch(names, rows):
    i = names.index("pitch_1fx")
    return [n for j, n in enumerate(names) if j != i], [[c for j, c in enumerate(r) if j != i] for r in rows]


BAD_FILES = [
    ("not-a-log", lambda n, r: (["a", "b"], [["1", "2"]]), "is not a lambert-sas log"),
    ("missing-column", _no_pitch, r"lacks required column\(s\): pitch_1fx"),
    ("backwards", _backwards, r"line 10: 'flight times' goes back"),
    ("out-of-range", _too_high, r"line 4: m3pwm_0tu is 70000, outside the declared range \[0, 65535\]"),
    ("ragged", lambda n, r: (n, [*r[:3], r[3][:10], *r[4:]]), "line 5: 10 cells"),
]


@pytest.mark.parametrize("case, change, gist", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_files_exit_3_with_one_line_and_leave_nothing(cf_log, tmp_path, capsys, case, change, gist):
    log = edited(cf_log, tmp_path / f"{case}.csv", change)
    out = tmp_path / "out" / "real.npz"
    code, _, err = run_import(capsys, log, out)
    assert code == 3 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("mjlearn import: error:") and re.search(gist, err), err
    assert not out.exists() and not (out.parent.exists() and any(out.parent.iterdir()))


BAD_OPTIONS = [
    (["--format", "csv"], "unknown log format 'csv'"),
    (["--accel-units", "ft/s2"], "--accel-units must be one of g, m/s2"),
    (["--on-bad-row", "ignore"], "--on-bad-row must be one of skip, error"),
    (["--negate", "pitchh"], "--negate names unknown variable"),
    (["--action-range", "5"], "--action-range expects LOW,HIGH"),
    (["--dt", "-1"], "--dt must be a finite number of seconds > 0"),
    (["--robot", "nosuch"], "unknown robot 'nosuch'"),
]


@pytest.mark.parametrize("flags, gist", BAD_OPTIONS, ids=[f[0][0] for f in BAD_OPTIONS])
def test_bad_options_exit_2_with_one_line(cf_log, tmp_path, capsys, flags, gist):
    out = tmp_path / "real.npz"
    argv = ["import", str(cf_log), "--out", str(out), *flags]
    if "--format" not in flags:
        argv += ["--format", "lambert-sas"]
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and gist in err, err
    assert not out.exists()


def test_missing_file_and_missing_dt_are_refused(tmp_path, capsys):
    code, _, err = run_import(capsys, tmp_path / "nope.csv", tmp_path / "o.npz")
    assert code == 3 and "does not exist" in err
    log = ionocraft_log(tmp_path / "iono.csv")
    code, _, err = run_import(capsys, log, tmp_path / "o.npz", "--robot", "ionocraft")
    assert code == 2 and "give the control period with --dt" in err and not (tmp_path / "o.npz").exists()


# -- the shared real log ----------------------------------------------------------------------------
@pytest.mark.skipif(not REAL, reason="set MJLEARN_REAL_CRAZYFLIE to the shared crazyflie_lambert_sas.csv")
def test_shared_crazyflie_log():
    data, report = import_log(REAL, "lambert-sas", ImportOptions(robot="crazyflie"))
    assert (report.rows, report.transitions, report.flights) == (2802, 2802, 120)  # the README's counts
    assert report.episodes == 214 and report.episode_ends["new_flight"] == 119
    assert report.checks["dx_disagrees_rows"] == 554  # "about a fifth of the rows"
    assert all(0.9 < s < 1.1 for s in report.checks["angle_rate_over_gyro"].values())  # pitch sign right
    assert report.control_dt == pytest.approx(0.0404, abs=1e-3) and report.long_steps > 200
    assert data.meta.channels == ("dt", "vbat", "airborne")
    airborne = data.channels[:, 2]
    assert 0.1 < 1.0 - airborne.mean() < 0.25  # rows before take-off: motors spinning up on the ground
    assert np.all(data.actions >= 0) and np.all(data.actions <= 65535)
    assert math.isclose(np.median(data.observations[:, -1]), 10.23, abs_tol=0.1)
    with open(REAL, newline="") as handle:
        assert next(csv.reader(handle)) == header()  # the test logs are laid out as the real one
