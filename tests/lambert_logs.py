"""Small lambert-sas logs written for the tests: simulated Crazyflie and Ionocraft flights, and an
Ionocraft-style log of random numbers.

`crazyflie_log` flies the MJCF Crazyflie (noisy PID, the IMU observation set) and writes the
flights as the real log is written (the column layout of the shared file): gyro in deg/s, angles in
degrees with pitch of the opposite sign (the Crazyflie firmware's), accelerometer in m/s^2, PWM
commands from Förster's thrust map for motors M1 front right, M2 back right, M3 back left, M4 front
left (the MJCF's rotors 4, 1, 2, 3), a row index with trimmed rows, a flight clock and vbat.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from mjlearn.experiments.collect import CollectConfig, collect

VARS = ("omegax", "omegay", "omegaz", "pitch", "roll", "yaw", "linax", "linay", "linaz")
MOTOR_ROTOR = (3, 0, 1, 2)  # MJCF actuator index of logged motors M1..M4
FORSTER = (2.130295e-11, 1.032633e-6, 5.484560e-4)


def header(full: bool = True) -> list[str]:
    """The shared log's columns (`full`), or the Ionocraft log's fewer ones."""
    now = [f"{v}_0tx" if v != "linaz" else "linyz_0tx" for v in VARS]
    acts = [f"m{i}pwm_0tu" for i in range(1, 5)]
    dx = [f"{v}_0dx" if v != "linaz" else "linyz_0dx" for v in VARS]
    history = [f"{v}_{k}tx" for k in (1, 2, 3) for v in VARS] + [
        f"m{i}pwm_{k}tu" for k in (1, 2, 3) for i in range(1, 5)
    ]
    nxt = [f"{v}_1fx" for v in VARS]
    if not full:
        return ["", *now, *acts, *dx, *history, *nxt]
    return [
        "",
        *now,
        *acts,
        *dx,
        "timesteps",
        "objective vals",
        "flight times",
        *history,
        *nxt,
        "term",
        "vbat",
    ]


def pwm(thrust: np.ndarray, coefficients=FORSTER) -> np.ndarray:
    """A thrust map a2 p^2 + a1 p + a0 inverted (Förster's unless given): per-motor thrust (N) -> command."""
    a2, a1, a0 = coefficients
    return (-a1 + np.sqrt(a1 * a1 - 4 * a2 * (a0 - np.asarray(thrust)))) / (2 * a2)


def to_log(imu: np.ndarray, variables) -> np.ndarray:
    """(n, 9) mjlearn IMU rows (any order, named) -> (n, 9) log values in VARS order and log units."""
    index = {v: variables.index(v) for v in variables}
    deg = 180.0 / math.pi
    columns = [
        imu[:, index["gx"]] * deg,
        imu[:, index["gy"]] * deg,
        imu[:, index["gz"]] * deg,
        -imu[:, index["pitch"]] * deg,
        imu[:, index["roll"]] * deg,
        imu[:, index["yaw"]] * deg,
        imu[:, index["ax"]],
        imu[:, index["ay"]],
        imu[:, index["az"]],
    ]
    return np.stack(columns, axis=1)


def write(path: Path, rows: list[dict], columns: list[str]) -> Path:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([row.get(c, "") for c in columns])
    return path


def rows_of_flight(
    states, pwms, step_ms, start_index, trimmed=(), flight_start_ms=0.0, vbat0=4000.0
) -> list[dict]:
    """Rows of one flight: (T+1, 9) log states, (T, 4) commands; rows in `trimmed` left out."""
    rows, clock = [], flight_start_ms
    for t in range(pwms.shape[0]):
        row = {"": start_index + t}
        for i, v in enumerate(VARS):
            now = "linyz_0tx" if v == "linaz" else f"{v}_0tx"
            change = "linyz_0dx" if v == "linaz" else f"{v}_0dx"
            row[now], row[f"{v}_1fx"] = states[t, i], states[t + 1, i]
            row[change] = states[t + 1, i] - states[t, i]
            for k in (1, 2, 3):
                row[f"{v}_{k}tx"] = states[max(t - k + 1, 0), i]
        for m in range(4):
            row[f"m{m + 1}pwm_0tu"] = pwms[t, m]
            for k in (1, 2, 3):
                row[f"m{m + 1}pwm_{k}tu"] = pwms[max(t - k + 1, 0), m]
        row.update({"timesteps": step_ms, "objective vals": -1.0, "flight times": clock, "term": 0.0})
        row["vbat"] = vbat0 - 2.0 * t
        clock += step_ms
        if t not in trimmed:
            rows.append(row)
    return rows


def crazyflie_log(path: Path, flights: int = 3, steps: int = 12, seed: int = 0, trimmed=(5,)) -> Path:
    """Simulated Crazyflie flights written as a lambert-sas log (see the module docstring)."""
    data = collect(
        CollectConfig(
            robot="crazyflie", controller="pid-noise", episodes=flights, steps=steps, seed=seed, obs="imu"
        )
    )[0]
    rows, index = [], 43
    for e in range(data.n_episodes):
        _, observations, thrusts = data.episode(e)
        states = to_log(observations, list(data.variables))
        commands = np.stack([pwm(thrusts[:, r]) for r in MOTOR_ROTOR], axis=1)
        step_ms = 1e3 * data.meta.control_dt
        rows += rows_of_flight(states, commands, step_ms, index, trimmed if e == 0 else ())
        index += thrusts.shape[0] + 7  # the authors' trimming leaves gaps between flights too
    return write(path, rows, header())


def ionocraft_flight_log(path: Path, robot: str, steps: int, seed: int = 1, curvature: float = 0.0) -> Path:
    """One flight of `robot` (an Ionocraft MJCF: a perturbed one, say) by the noisy PID, written as
    the Ionocraft's lambert-sas log (mjlearn.data.lambert_sas): no clock or vbat, gyro columns all
    zero, angles in degrees, the accelerometer in g with z down, thruster i's command from the
    format's Ionocraft map with the quadratic term x (1 + `curvature`), inverted (0..3000, whole)."""
    from mjlearn.data.lambert_sas import pwm_map

    data = collect(
        CollectConfig(robot=robot, controller="pid-noise", episodes=1, steps=steps, seed=seed, obs="imu")
    )[0]
    _, observations, thrusts = data.episode(0)
    states = to_log(observations, list(data.variables))
    states[:, 0:3] = 0.0  # the Ionocraft's log has no gyro
    states[:, 3] *= -1.0  # to_log writes the Crazyflie firmware's pitch; the Ionocraft logs it as is
    states[:, 6:9] /= 9.80665
    states[:, 8] *= -1.0
    a2, a1, a0 = pwm_map("ionocraft").thrust
    high = pwm_map("ionocraft").high
    commands = np.clip(pwm(np.maximum(thrusts, 0.0), (a2 * (1.0 + curvature), a1, a0)), 0.0, high).round()
    rows = rows_of_flight(states, commands, 1e3 * data.meta.control_dt, 0)
    return write(path, rows, header(full=False))


def ionocraft_log(path: Path, steps: int = 30, seed: int = 0) -> Path:
    """An Ionocraft-style log: no clock, vbat or bookkeeping columns, PWM 0..3000, gyro all zero,
    accelerometer in g with z reading about -1 at rest; two runs split by a row-index jump."""
    rng = np.random.default_rng(seed)
    states = np.zeros((steps + 1, 9))
    states[:, 3:6] = np.cumsum(rng.normal(0, 0.5, (steps + 1, 3)), axis=0)  # degrees
    states[:, 6:8] = rng.normal(0, 0.05, (steps + 1, 2))
    states[:, 8] = -1.0 + rng.normal(0, 0.02, steps + 1)
    commands = rng.uniform(500, 2500, (steps, 4)).round()
    rows = rows_of_flight(states, commands, 1.0, 10, trimmed=(steps // 2,))
    return write(path, rows, header(full=False))
