"""The physics model on a log without a gyro (the Ionocraft's): each start's body rates are read off
the attitude, as calibrate's windows start, and carried through an open loop.

The log is one flight of a perturbed Ionocraft MJCF by the noisy PID, written in the Ionocraft's
lambert-sas format at test time (tests/lambert_logs.py) and imported; the same flight collected with
its gyro gives the true body rates. The model flies that MJCF, so what differs between the gyro-less
data and the same data with the gyro is the start rates alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lambert_logs import ionocraft_flight_log
from rounding import EPS
from test_calibrate_ionocraft import TRUE, imported

from mjlearn.calibration.shooting import Shooter
from mjlearn.calibration.twin import twin_spec, write_twin
from mjlearn.data import Dataset
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import make_model
from mjlearn.robots import load_robot
from mjlearn.robots.attitude_rates import RATE_ROWS

STEPS, K = 600, 10  # 0.6 s of flight at 1 kHz; open loops of 10 rows (the MPC's horizon's order)
MOTOR_ROWS = 100  # the history window: the motors' filter state is read off its commands (5 tau)
GYRO = ("gx", "gy", "gz")


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> tuple[Path, Dataset, np.ndarray]:
    """The perturbed MJCF (noise-free sensors), its imported gyro-less log and the flight's gyro."""
    tmp = tmp_path_factory.mktemp("gyroless")
    twin = write_twin(twin_spec(load_robot("ionocraft"), TRUE, {}), tmp / "ionocraft_twin.xml", "test")
    log = ionocraft_flight_log(tmp / "iono.csv", str(twin), steps=STEPS, curvature=TRUE.curvature)
    sim = collect(
        CollectConfig(robot=str(twin), controller="pid-noise", episodes=1, steps=STEPS, seed=1, obs="imu")
    )[0]
    return twin, imported(log), sim.observations[:, [sim.variables.index(g) for g in GYRO]]


def with_gyro(data: Dataset, gyro: np.ndarray) -> Dataset:
    meta = data.meta.replace(
        variables=(*data.variables, *GYRO), units=(*data.meta.units, "rad/s", "rad/s", "rad/s")
    )
    observations = np.concatenate([data.observations, gyro], axis=1)
    return Dataset(data.states, observations, data.actions, data.lengths, meta)


def physics(twin: Path, data: Dataset, **options):
    model = make_model("physics", data.robot, data.variables, options={"robot": str(twin), **options})
    model.fit(data)
    return model


def open_loops(model, data: Dataset, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, K + 1, 3) predicted and logged roll, pitch, yaw of K-row open loops from `starts`."""
    t = model.transitions(data)
    rows = starts[:, None] + np.arange(K + 1)[None, :]
    predicted = model.open_loop(t.x[starts], t.u[rows[:, :K]], context=t.context[starts]).numpy()
    angles = [model.variables.index(a) for a in ("roll", "pitch", "yaw")]
    return predicted[:, :, angles], t.x[rows][:, :, angles]


def test_without_a_gyro_the_window_holds_the_rows_the_rates_are_read_from(flight):
    """history 0 is raised to RATE_ROWS (the residual's with it), and the start rates are calibrate's."""
    twin, data, _ = flight
    model = physics(twin, data)
    assert model.rates_from_attitude and model.history == RATE_ROWS
    residual = make_model("residual", data.robot, data.variables, options={"robot": str(twin)})
    assert residual.history == RATE_ROWS and residual.correction.history == RATE_ROWS
    assert not physics(twin, with_gyro(data, np.zeros((data.observations.shape[0], 3)))).history
    t = model.transitions(data)
    starts = np.arange(RATE_ROWS, STEPS, 37)
    expected = Shooter(load_robot("ionocraft"), data).attitude_rates(starts)
    rates = model.start_rates(t.x[starts], t.context[starts])
    np.testing.assert_allclose(rates, expected, rtol=0, atol=1e4 * EPS * np.abs(expected).max())


def test_open_loop_attitude_follows_the_log_from_rates_read_off_the_attitude(flight):
    """Without a gyro, K-row open loops of the roll/pitch/yaw differ from the same model's on the
    logged gyro by the start rates' error times the time flown (first order: no torque depends on
    the rates; second-order terms are |w| t_K < 1 % of it), while zero start rates are far off."""
    twin, data, gyro = flight
    delay = {"history": MOTOR_ROWS, "action_delay": TRUE.latency}
    gyroless = physics(twin, data, **delay)
    logged = physics(twin, with_gyro(data, gyro), **delay)
    at_rest = physics(twin, with_gyro(data, np.zeros_like(gyro)), **delay)
    starts = np.arange(MOTOR_ROWS, STEPS - TRUE.latency - K, 7)
    predicted, true = open_loops(gyroless, data, starts)
    reference, _ = open_loops(logged, with_gyro(data, gyro), starts)
    still, _ = open_loops(at_rest, with_gyro(data, np.zeros_like(gyro)), starts)

    body_rates = logged.transitions(with_gyro(data, gyro)).x[starts][
        :, [logged.variables.index(g) for g in GYRO]
    ]
    t = gyroless.transitions(data)
    estimate = gyroless.start_rates(t.x[starts], t.context[starts])
    error = np.linalg.norm(estimate - body_rates, axis=1)  # (N,) rad/s
    assert np.sqrt(np.mean(error**2)) < 0.3 * np.sqrt(np.mean(np.sum(body_rates**2, axis=1)))
    flown = np.arange(K + 1) * data.meta.control_dt  # s
    pitch = np.abs(true[:, :, 1]).max()
    bound = 1.05 * error[:, None] * flown[None, :] / np.cos(pitch) + 1e3 * EPS * np.pi
    assert np.all(np.linalg.norm(predicted - reference, axis=2) <= bound)

    def rms(angles: np.ndarray) -> np.ndarray:  # (K + 1,) over starts and axes
        return np.sqrt(np.mean((angles - true) ** 2, axis=(0, 2)))

    assert np.all(rms(predicted) <= rms(reference) + np.sqrt(np.mean(bound**2, axis=0)))
    assert np.all(rms(still)[3:] > 3 * rms(predicted)[3:])
