"""The Ionocraft path of `mjlearn calibrate` (issue 40): its lambert-sas log (PWM 0..3000, gyro
columns all zero, the accelerometer in g with z down), imported, calibrated and flown as a twin.

The logs are one long flight of an Ionocraft MJCF by the noisy PID (tests/lambert_logs.py), written
in the format of the shared Ionocraft log; a perturbed MJCF's log is what calibration recovers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lambert_logs import ionocraft_flight_log
from rounding import EPS

from mjlearn.calibration.identify import CalibrationConfig, identify
from mjlearn.calibration.run import split_flights
from mjlearn.calibration.shooting import Parameters, Shooter
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.cli import main
from mjlearn.data import Dataset
from mjlearn.data.importers import import_log
from mjlearn.data.lambert_sas import pwm_map
from mjlearn.data.log_import import STANDARD_GRAVITY, ImportOptions
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.robots import load_robot
from mjlearn.robots.state import euler_to_quat

# thrust per thruster, PWM curvature, inertia (z: no yaw torque, not identifiable), tau, latency
TRUE = Parameters((1.15, 0.85, 1.1, 0.9), 0.2, (1.25, 0.75, 1.0), 0.02, 2, (0.0, 0.0, 0.0))
ATTITUDE_NOISE, ACCEL_NOISE = 2e-4, 0.05  # rad (the real log's 0.01 degree steps), m/s^2
MJLEARN = [sys.executable, "-m", "mjlearn"]


def perturbed(tmp_path: Path) -> Path:
    noise = {a: {"std": ATTITUDE_NOISE} for a in ("roll", "pitch", "yaw")}
    noise.update({a: {"std": ACCEL_NOISE} for a in ("ax", "ay", "az")})
    return write_twin(twin_spec(load_robot("ionocraft"), TRUE, noise), tmp_path / "perturbed.xml", "test")


def imported(log: Path) -> Dataset:
    return import_log(log, "lambert-sas", ImportOptions(robot="ionocraft", dt=0.001))[0]


def test_the_ionocraft_format_reads_a_flight_back_in_mjlearn_units(tmp_path):
    """The format's defaults (accelerometer in g, z negated, thrusters 1..4) give back the flown IMU
    readings and, through the Ionocraft map, the thrusts, to the log's whole-number commands."""
    log = ionocraft_flight_log(tmp_path / "iono.csv", "ionocraft", steps=200)
    data = imported(log)
    sim = collect(
        CollectConfig(robot="ionocraft", controller="pid-noise", episodes=1, steps=200, seed=1, obs="imu")
    )[0]
    assert data.variables == ("roll", "pitch", "yaw", "ax", "ay", "az")  # the all-zero gyro is dropped
    assert data.n_flights == 1 and data.meta.action_range == (0.0, 3000.0)
    columns = [sim.variables.index(v) for v in data.variables]
    np.testing.assert_allclose(
        data.observations, sim.observations[:, columns], rtol=1e3 * EPS, atol=1e3 * EPS
    )
    assert np.median(data.observations[:, -1]) > 0.9 * STANDARD_GRAVITY  # z up, as mjlearn's IMU
    thrust = pwm_map("ionocraft").thrust_newtons(data.actions)
    a2, a1, _ = pwm_map("ionocraft").thrust
    half_step = 0.5 * (2 * a2 * 3000.0 + a1)  # the most half a command step changes a thrust
    assert np.all(np.abs(thrust - np.clip(sim.actions, 0.0, 2.5e-4)) <= half_step * (1 + 1e-9))


def test_without_a_gyro_windows_start_from_the_attitude_rates():
    """Euler angles quadratic in time (a constant angular acceleration of each angle): the rates read
    off the attitude's last rows are the body rates, to float64 rounding; the body rate computed
    independently, from the quaternion's derivative (w = 2 q* dq/dt)."""
    robot = load_robot("ionocraft")
    data = collect(
        CollectConfig(robot="ionocraft", controller="pid-noise", episodes=1, steps=40, seed=1, obs="imu")
    )[0]
    keep = [data.variables.index(v) for v in ("roll", "pitch", "yaw", "ax", "ay", "az")]
    meta = data.meta.replace(
        variables=tuple(data.variables[i] for i in keep), units=tuple(data.meta.units[i] for i in keep)
    )
    t = np.arange(data.observations.shape[0]) * data.meta.control_dt
    start, rate, accel = np.array([0.1, -0.2, 0.3]), np.array([2.0, -1.5, 0.7]), np.array([40.0, 25.0, -30.0])

    def euler(time):
        return start + rate * np.asarray(time)[..., None] + 0.5 * accel * np.asarray(time)[..., None] ** 2

    observations = data.observations[:, keep].copy()
    observations[:, :3] = euler(t)
    shooter = Shooter(robot, Dataset(data.states, observations, data.actions, data.lengths, meta))
    assert not shooter.gyro
    starts = shooter.windows(5, 5).start
    assert starts.min() >= 7 and len(starts) >= 5
    delta = 1e-6  # s: the quaternion's derivative by central differences (error ~ delta^2)
    q = euler_to_quat(euler(t[starts]))
    dq = (euler_to_quat(euler(t[starts] + delta)) - euler_to_quat(euler(t[starts] - delta))) / (2 * delta)
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    true = 2.0 * quat_multiply(conj, dq)[:, 1:]
    scale = np.abs(true).max()
    np.testing.assert_allclose(shooter.attitude_rates(starts), true, rtol=0, atol=1e6 * EPS * scale)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def test_calibrate_cli_imports_calibrates_and_flies_an_ionocraft_twin(tmp_path, capsys):
    """import -> calibrate -> run --robot twin.xml on one long flight (split in time blocks), and
    train and evaluate on it as a new user would (in one process; run is flown as a new one)."""
    log = ionocraft_flight_log(
        tmp_path / "iono.csv", str(perturbed(tmp_path)), steps=600, curvature=TRUE.curvature
    )
    npz, out, model = tmp_path / "iono.npz", tmp_path / "twin", tmp_path / "m"
    imports = ["import", "--format", "lambert-sas", str(log), "--robot", "ionocraft", "--dt", "0.001"]
    calibrates = ["calibrate", "--data", str(npz), "--robot", "ionocraft", "--out", str(out), "--k", "5"]
    for verb, said in (
        ([*imports, "--out", str(npz)], "wrote"),
        ([*calibrates, "--max-nfev", "3", "--max-latency", "1"], "latency 1"),
        # one flight: train cuts time blocks, evaluate's default horizon fits the short test block
        (["train", "--data", str(npz), "--model", "lstsq", "--out", str(model)], "contiguous time blocks"),
        (
            ["evaluate", "--model", str(model), "--data", str(npz), "--out", str(tmp_path / "ev")],
            "(default: at most 50",
        ),
    ):
        code, printed = main(verb), capsys.readouterr()
        assert code == 0 and said in printed.out + printed.err, (verb, printed.err)
    record = json.loads((out / "calibration.json").read_text())
    assert record["flights"]["train"] == record["flights"]["held_out"] == [0]  # time blocks of one flight
    assert "gyro_bias" not in record["intervals_95"] and "roll" in record["noise"]
    twin = out / "ionocraft_twin.xml"
    flown = tmp_path / "flown"
    run = ["run", "--robot", str(twin), "--model", "lstsq", "--controller", "mpc", "--explore-episodes", "2"]
    run += ["--explore-steps", "50", "--seconds", "0.05", "--out", str(flown)]
    done = subprocess.run([*MJLEARN, *run], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode in (0, 1), done.stderr  # 1: its flights failed the task; it flew all the same
    metrics = json.loads((flown / "metrics.json").read_text())
    assert metrics["robot"] == "ionocraft_twin" and metrics["data_transitions"] == 100
    assert load_robot(twin).control_latency == record["parameters"]["latency"]


@pytest.mark.slow  # ~2 min; the fast tests above read the format, start windows without a gyro and run the CLI
def test_calibrate_recovers_a_perturbed_ionocraft_from_its_log(tmp_path):
    """4 s of one flight at 1 kHz, imported as the format says, calibrated on its first 3 s: each
    identifiable parameter within its interval and 5 % (latency exactly), the attitude noise within 5 %.
    The PWM curvature only within its interval: near hover it trades against the thrust scales."""
    log = ionocraft_flight_log(
        tmp_path / "iono.csv", str(perturbed(tmp_path)), 5000, curvature=TRUE.curvature
    )
    train, _ = split_flights(imported(log))
    robot = load_robot("ionocraft")
    fit = identify(robot, train, CalibrationConfig(k=10, stride=20, max_nfev=30, max_latency=3))
    p = fit.parameters
    assert p.latency == TRUE.latency
    for name, true, found, intervals in (
        ("thrust_scale", TRUE.thrust_scale, p.thrust_scale, fit.intervals["thrust_scale"]),
        ("inertia_scale", TRUE.inertia_scale[:2], p.inertia_scale[:2], fit.intervals["inertia_scale"][:2]),
        ("motor_tau", [TRUE.motor_tau], [p.motor_tau], fit.intervals["motor_tau"]),
    ):
        np.testing.assert_allclose(found, true, rtol=0.05, err_msg=name)
        assert all(low <= t <= high for t, (low, high) in zip(true, intervals)), (name, intervals)
    ((low, high),) = fit.intervals["curvature"]
    assert low <= TRUE.curvature <= high
    for angle in ("roll", "pitch"):
        assert fit.noise[angle]["std"] == pytest.approx(ATTITUDE_NOISE, rel=0.05), angle
