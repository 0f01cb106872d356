"""Observation sets and sensor models: variables, IMU readings, noise and measurement rate."""

import numpy as np
import pytest
from rounding import sum_rounding

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn import suite
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES, quat_to_euler
from mjlearn.sim.attitude_filter import AttitudeFilter
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.sim.sensors import IMU_NAMES, ObservationModel


class SensorSpy(BaseCallback):
    """Keeps MuJoCo's own sensor readings and what the observer reported, after every control step."""

    def __init__(self, env):
        self.env, self.readings, self.measured, self.true = env, [], [], []

    def after_control_step(self, transition):
        data = self.env.physics.named.data.sensordata
        quat = np.array(data["orientation"])
        self.readings.append(np.concatenate([data["accelerometer"], data["gyro"], quat_to_euler(quat)]))
        self.measured.append(transition.next_observation["measured"])
        self.true.append(transition.next_observation["state"])


def fly(robot, observer, seconds, seed=0):
    env = suite.load(robot, "hover", task_kwargs={"random": seed})
    spy = SensorSpy(env)
    controller = make_controller("random", env.task.robot, seed=seed)
    run_episode(env, controller, [spy], seconds=seconds, observer=observer, observer_seed=seed)
    return env, spy


def test_full_is_the_ground_truth_state():
    model = ObservationModel("full")
    assert model.variables == STATE_NAMES and model.units[0] == "m" and model.units[-1] == "rad/s"
    _, spy = fly("crazyflie", model, 0.2)
    assert np.array_equal(np.stack(spy.measured), np.stack(spy.true))


@pytest.mark.parametrize("robot", ["ionocraft", "crazyflie"])
def test_imu_observations_are_mujocos_sensor_readings(robot):
    model = ObservationModel("imu")
    assert model.variables == IMU_NAMES
    assert model.units[:3] == ("m/s^2",) * 3 and model.units[3:6] == ("rad/s",) * 3
    env, spy = fly(robot, model, 10 * load_robot(robot).control_dt)
    assert np.array_equal(np.stack(spy.measured), np.stack(spy.readings))
    # the gyro is the body rate of the state, and the framequat angles are the state's Euler angles
    true = np.stack(spy.true)
    # MuJoCo's site-frame readings against the state: 3-term products with a rotation matrix whose
    # entries carry a few roundings each: 32 eps of a row's L1 norm
    for measured, state in ((slice(3, 6), slice(9, 12)), (slice(6, 9), slice(6, 9))):
        atol = sum_rounding(np.abs(true[:, state]).sum(axis=1), terms=32)
        np.testing.assert_allclose(np.stack(spy.measured)[:, measured], true[:, state], rtol=0, atol=atol)


def test_named_subset_picks_columns_in_the_given_order():
    model = ObservationModel("gz,x,roll,az")
    assert model.variables == ("gz", "x", "roll", "az")
    assert model.units == ("rad/s", "m", "rad", "m/s^2")
    _, spy = fly("crazyflie", model, 0.1)
    readings, true = np.stack(spy.readings), np.stack(spy.true)
    expected = np.stack([readings[:, 5], true[:, 0], readings[:, 6], readings[:, 2]], axis=1)
    assert np.array_equal(np.stack(spy.measured), expected)


def test_noise_has_the_configured_std_per_variable():
    std = np.array([0.01, 0.0, 0.2, 1e-3, 0.05, 0.5, 0.02, 0.03, 0.04])
    model = ObservationModel("imu", noise=std)
    model.reset(7)
    true = np.tile(np.arange(9.0), (20000, 1))
    observations = {
        "accelerometer": true[:, 0:3],
        "gyro": true[:, 3:6],
        "orientation": np.tile([1.0, 0, 0, 0], (20000, 1)),
    }
    measured = model.measure(observations, np.arange(20000) * 1e-3)
    errors = measured - model.true_values(observations)
    np.testing.assert_allclose(errors.std(axis=0), std, rtol=0.03)
    np.testing.assert_allclose(errors.mean(axis=0), 0.0, atol=0.01)
    assert np.all(errors[:, 1] == 0.0)  # exact: a zero std adds 0.0 * noise


def test_one_noise_std_for_all_variables_and_seeded_streams():
    model = ObservationModel("x,y", noise=0.1)
    assert model.noise.tolist() == [0.1, 0.1]
    obs = {"state": np.zeros(12)}
    model.reset(3)
    first = [model(obs, t * 0.01) for t in range(5)]
    model.reset(3)
    again = [model(obs, t * 0.01) for t in range(5)]
    assert np.array_equal(first, again) and not np.array_equal(first[0], first[1])


def test_measurement_rate_holds_the_last_measurement():
    # Ionocraft: control at 1 kHz, IMU at 100 Hz -> a new measurement every 10 control steps
    model = ObservationModel("imu", rate_hz=100.0)
    _, spy = fly("ionocraft", model, 0.035)
    measured, readings = np.stack(spy.measured), np.stack(spy.readings)
    times = (np.arange(len(measured)) + 1) * 1e-3
    fresh = np.flatnonzero(np.any(np.diff(measured, axis=0) != 0, axis=1)) + 1
    assert fresh.tolist() == [9, 19, 29]  # the steps that end at t = 10, 20, 30 ms
    np.testing.assert_allclose(times[fresh], [0.01, 0.02, 0.03])
    assert np.array_equal(measured[fresh], readings[fresh])  # measured when due ...
    for block in np.split(measured, fresh):  # ... and held until the next one
        assert np.all(block == block[0])


def test_same_rate_as_control_measures_every_step():
    model = ObservationModel("imu", rate_hz=1000.0)
    _, spy = fly("ionocraft", model, 0.01)
    assert np.array_equal(np.stack(spy.measured), np.stack(spy.readings))


def test_bad_observation_configs_are_refused():
    with pytest.raises(UnknownNameError, match="observation variable"):
        ObservationModel("x,altitude")
    with pytest.raises(ConfigError, match="one per variable"):
        ObservationModel("x,y", noise=[0.1, 0.2, 0.3])
    with pytest.raises(ConfigError, match=">= 0"):
        ObservationModel("imu", noise=-0.1)
    with pytest.raises(ConfigError, match="rate"):
        ObservationModel("imu", rate_hz=0.0)
    with pytest.raises(ConfigError, match="repeat"):
        ObservationModel("x,x")


def test_dataset_records_variables_units_and_observation_config():
    config = CollectConfig(
        robot="crazyflie", episodes=2, steps=5, obs="imu", noise=0.01, rate_hz=25.0, seed=4
    )
    data, _ = collect(config)
    meta = data.meta
    assert meta.variables == IMU_NAMES and data.variables == IMU_NAMES
    assert meta.units[0] == "m/s^2"
    assert meta.observation == {
        "obs": "imu",
        "variables": list(IMU_NAMES),
        "units": list(meta.units),
        "noise": [0.01] * 9,
        "bias": [0.0] * 9,
        "rate_hz": 25.0,
        "attitude_filter": None,  # the ideal Crazyflie reads its attitude raw
    }
    assert data.observations.shape == (12, 9) and data.states.shape == (12, 12)
    assert not np.array_equal(data.observations[:, 6:9], data.states[:, 6:9])  # noisy, beside the truth


@pytest.mark.parametrize("tau, period", [(0.0, 0.01), (0.5, -0.01), (float("nan"), 0.01)])
def test_attitude_filter_refuses_a_time_that_is_not_positive(tau, period):
    with pytest.raises(ConfigError, match="attitude filter .* must be a finite number of seconds > 0"):
        AttitudeFilter(tau, period)
