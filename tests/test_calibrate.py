"""`mjlearn calibrate` (issue 40): parameters of a perturbed MJCF recovered from its own flights.

The logs are flown by mjlearn's simulator (the exploration PID of `mjlearn collect`, the loop's
latency pipeline, the IMU's noise) on a robot perturbed in thrust (per motor), inertia (per axis),
motor lag and latency; calibration starts from the nominal MJCF and knows none of them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjlearn.calibration.identify import CalibrationConfig, identify
from mjlearn.calibration.shooting import Parameters
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.robots import load_robot

RUN_TWIN = [
    "run",
    "--model",
    "lstsq",
    "--controller",
    "mpc",
    "--explore-episodes",
    "2",
    "--explore-steps",
    "50",
]
RUN_TWIN += ["--seconds", "0.5"]  # explores, fits and flies the twin, briefly
TRUE = Parameters((1.15, 0.85, 1.1, 0.9), 0.0, (1.25, 0.75, 1.2), 0.035, 1, (0.0, 0.0, 0.0))
NOISE = dict(
    zip(
        ("gx", "gy", "gz", "roll", "pitch", "yaw", "ax", "ay", "az"), (0.01,) * 3 + (0.002,) * 3 + (0.05,) * 3
    )
)


def perturbed_log(tmp_path: Path, episodes: int, steps: int, least: int | None = None):
    """A perturbed Crazyflie (TRUE, NOISE) written as a twin MJCF, and its PID-flown IMU log of at
    least `least` transitions (default: every episode flown whole; the PID's flights on the perturbed
    robot may drift out of the flight box before their end)."""
    robot = load_robot("crazyflie")
    noise = {v: {"std": s} for v, s in NOISE.items()}
    path = write_twin(twin_spec(robot, TRUE, noise), tmp_path / "perturbed.xml", "perturbed for a test")
    config = CollectConfig(
        robot=str(path),
        controller="pid-noise",
        episodes=episodes,
        steps=steps,
        obs="imu",
        seed=1,
        sigma=0.003,
    )
    data, summary = collect(config)
    assert summary.transitions >= (least or episodes * steps), summary.early_ends
    return robot, data, path


def check_recovered(fit, tolerance: float = 0.05) -> None:
    p = fit.parameters
    assert p.latency == TRUE.latency
    for name in ("thrust_scale", "inertia_scale", "motor_tau"):
        true = np.atleast_1d(getattr(TRUE, name))
        found = np.atleast_1d(getattr(p, name))
        np.testing.assert_allclose(found, true, rtol=tolerance, err_msg=name)
        for value, (low, high) in zip(true, fit.intervals[name]):
            assert low <= value <= high, (name, value, low, high)
    for variable, std in NOISE.items():
        if variable in ("ax", "ay"):
            continue  # no drag: the body's x and y specific force is pure noise, read the same way
        assert fit.noise[variable]["std"] == pytest.approx(std, rel=tolerance), variable


def test_calibrate_recovers_a_perturbed_crazyflie_from_60_s_of_flight(tmp_path):
    robot, data, _ = perturbed_log(tmp_path, episodes=15, steps=250, least=3000)  # 60 s or more at 50 Hz
    fit = identify(robot, data, CalibrationConfig(k=5, stride=10, max_nfev=20, max_latency=2))
    check_recovered(fit)
    assert min(fit.latency_cost, key=fit.latency_cost.get) == 1


def test_calibrate_cli_writes_a_twin_every_verb_loads(tmp_path):
    robot, data, _ = perturbed_log(tmp_path, episodes=8, steps=100)
    data.save(tmp_path / "log.npz")
    out = tmp_path / "twin"
    run = [sys.executable, "-m", "mjlearn"]
    done = subprocess.run(
        [
            *run,
            "calibrate",
            "--data",
            str(tmp_path / "log.npz"),
            "--out",
            str(out),
            "--k",
            "5",
            "--max-nfev",
            "5",
            "--max-latency",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "calibration.json").read_text())
    assert set(record["flights"]["train"]).isdisjoint(record["flights"]["held_out"])
    assert record["flights"]["held_out"]
    assert {"nominal", "twin"} <= set(record["kstep_nmse_held_out"])
    assert (out / "calibration.png").stat().st_size > 0
    twin = load_robot(out / "crazyflie_twin.xml")
    assert twin.control_latency == record["parameters"]["latency"]
    # MuJoCo writes MJCF numbers to 6 significant digits
    np.testing.assert_allclose(twin.motor_tau, record["parameters"]["motor_tau"], rtol=1e-5)
    for verb in (
        ["robots", str(out / "crazyflie_twin.xml")],
        ["rollout", "--robot", str(out / "crazyflie_twin.xml"), "--seconds", "0.2"],
        [*RUN_TWIN, "--robot", str(out / "crazyflie_twin.xml"), "--out", str(tmp_path / "flown")],
    ):
        done = subprocess.run([*run, *verb], capture_output=True, text=True, cwd=tmp_path)
        # run exits 1 when its flights fail the task: from 100 transitions they may; it flew all the same
        assert done.returncode in ((0, 1) if verb[0] == "run" else (0,)), (verb, done.stderr)
    flown = json.loads((tmp_path / "flown" / "metrics.json").read_text())  # explored, fitted and flew
    assert flown["robot"] == "crazyflie_twin" and flown["data_transitions"] == 100
    assert len(flown["eval_flights"]) >= 1 and flown["seconds_aloft"] > 0


def test_calibrate_refuses_data_without_the_attitude(tmp_path):
    """Windows start from the attitude (and, where the log has one, the gyro: the Ionocraft's has none,
    tests/test_calibrate_ionocraft.py)."""
    robot, data, _ = perturbed_log(tmp_path, episodes=1, steps=50)
    from mjlearn.errors import ConfigError

    names = ("ax", "ay", "az", "gx", "gy", "gz")
    keep = [data.variables.index(v) for v in names]
    without = data.meta.replace(variables=names, units=tuple(data.meta.units[i] for i in keep))
    from mjlearn.data import Dataset

    stripped = Dataset(
        data.states, data.observations[:, keep], data.actions, data.lengths, without, data.channels
    )
    with pytest.raises(ConfigError, match=r"the data lacks \['roll', 'pitch', 'yaw'\]"):
        identify(robot, stripped, CalibrationConfig(k=5))


def test_calibrate_recovers_a_perturbed_ionocraft(tmp_path):
    """The Ionocraft (its own axes, no yaw torque: its z inertia is held by the fit's bounds only,
    so it is not checked); the PID tips it within ~0.15 s, so the log is short."""
    robot = load_robot("ionocraft")
    true = Parameters((1.15, 0.85, 1.1, 0.9), 0.0, (1.25, 0.75, 1.0), 0.02, 2, (0.0, 0.0, 0.0))
    path = write_twin(twin_spec(robot, true), tmp_path / "iono.xml", "perturbed for a test")
    data, _ = collect(
        CollectConfig(robot=str(path), controller="pid-noise", episodes=4, steps=1000, obs="imu", seed=1)
    )
    fit = identify(robot, data, CalibrationConfig(k=10, stride=20, max_nfev=30, max_latency=3))
    assert fit.parameters.latency == 2
    np.testing.assert_allclose(fit.parameters.thrust_scale, true.thrust_scale, rtol=0.05)
    np.testing.assert_allclose(fit.parameters.inertia_scale[:2], true.inertia_scale[:2], rtol=0.05)
    assert fit.parameters.motor_tau == pytest.approx(true.motor_tau, rel=0.05)


def test_the_twin_counts_latency_in_its_own_control_steps(tmp_path):
    """A latency identified in a 25 Hz log's steps becomes the nearest whole number of the twin's
    50 Hz steps, and compare-models' action delay for that twin is in the data's steps again."""
    from mjlearn.experiments.model_comparison import twin_defaults

    robot = load_robot("crazyflie")
    log_dt = 2.02 * robot.control_dt  # the shared log's 40.4 ms against the MJCF's 20 ms
    path = write_twin(twin_spec(robot, TRUE, data_dt=log_dt), tmp_path / "crazyflie_twin.xml", "test")
    twin = load_robot(path)
    assert twin.control_latency == 2 * TRUE.latency
    assert twin_defaults({"robot": str(path)}, log_dt)["action_delay"] == TRUE.latency
    assert twin_defaults({"robot": str(path)})["action_delay"] == 2 * TRUE.latency  # the file's steps
