"""The physics and residual models: MuJoCo's MJCF step by step, and physics plus a learned correction.

On simulated data the physics model is the simulator, so it must predict it exactly; gains it is
asked to identify must come back from data made with known gains; PWM commands go through
Förster's map onto the rotors where the motors sit; rows on the ground rest on the MJCF's floor.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_data import (
    flight,
    one_torch_thread,  # noqa: F401  (one torch thread: the cores are shared)
)

from mjlearn.data import Dataset, DatasetMeta
from mjlearn.data.lambert_sas import pwm_map
from mjlearn.errors import ConfigError, DatasetError, ModelFileError
from mjlearn.evaluation import one_step, open_loop
from mjlearn.models import load_model, make_model
from mjlearn.mpc.dynamics import LearnedDynamics
from mjlearn.robots import load_robot

IMU = ("gx", "gy", "gz", "roll", "pitch", "yaw", "ax", "ay", "az")


def pwm_for(thrust_n: float) -> float:
    a2, a1, a0 = pwm_map("crazyflie").thrust
    return (-a1 + np.sqrt(a1 * a1 - 4 * a2 * (a0 - thrust_n))) / (2 * a2)


def pwm_rows(x: np.ndarray, u: np.ndarray, channels: dict[str, np.ndarray] | None = None) -> Dataset:
    """One-step episodes from rows of IMU observations x (n, 9) and PWM commands u (n, 4); the next
    states are placeholders (these data serve `predict`)."""
    n = x.shape[0]
    observations = np.repeat(x, 2, axis=0)
    names = tuple(channels or ())
    values = np.repeat(np.stack([channels[c] for c in names], 1), 2, axis=0) if names else None
    meta = DatasetMeta(
        robot="crazyflie",
        control_dt=0.04,
        variables=IMU,
        units=("",) * 9,
        state_variables=(),
        action_unit="pwm",
        action_range=(0.0, 65535.0),
        action_names=("u1", "u2", "u3", "u4"),
        channels=names,
        channel_units=("",) * len(names),
    )
    return Dataset(np.zeros((2 * n, 0)), observations, u, np.ones(n, dtype=np.int64), meta, values)


def predict(model, data: Dataset) -> np.ndarray:
    t = model.transitions(data)
    u = torch.as_tensor(t.u)
    return model.predict(
        torch.as_tensor(t.x), u[:, :4], channels=u[:, 4:] if model.channels else None
    ).numpy()


@pytest.mark.parametrize("obs", ["imu", "full"])
def test_physics_predicts_simulated_flights_exactly(obs):
    data = flight("crazyflie", episodes=4, steps=60, obs=obs)
    model = make_model("physics", "crazyflie", data.variables)
    model.fit(data)
    nmse = {v: e for v, e in one_step(model, data)["nmse"].items() if e is not None}
    assert len(nmse) >= 7 and max(nmse.values()) < 1e-12, nmse


def test_identify_recovers_known_gains():
    data = flight("crazyflie", episodes=4, steps=60, obs="imu")
    truth = make_model("physics", "crazyflie", data.variables)
    truth.fit(data)
    truth.gains.update(thrust=0.8, roll_torque=0.5, pitch_torque=0.3, yaw_torque=-0.1)
    episodes = []  # the same states and actions, with the next rows predicted by the altered simulator
    for e in range(data.n_episodes):
        states, observations, actions = data.episode(e)
        following = truth.predict(torch.as_tensor(observations[:-1]), torch.as_tensor(actions)).numpy()
        for t in range(actions.shape[0]):
            episodes.append(
                (states[t : t + 2], np.stack([observations[t], following[t]]), actions[t : t + 1])
            )
    altered = Dataset.from_episodes(episodes, data.meta.replace(end_reasons=()))
    model = make_model(
        "physics", "crazyflie", data.variables, identify="thrust,roll_torque,pitch_torque,yaw_torque"
    )
    fitted = model.fit(altered)["identified"]
    assert fitted == pytest.approx(
        {"thrust": 0.8, "roll_torque": 0.5, "pitch_torque": 0.3, "yaw_torque": -0.1}, rel=0.05
    )
    assert one_step(model, altered)["mean_nmse"] < 1e-3


def test_identify_recovers_a_known_motor_lag():
    data = flight("crazyflie", episodes=4, steps=60, obs="imu")
    truth = make_model("physics", "crazyflie", data.variables, history=1, motor_tau=0.03)
    truth.fit(data)
    episodes = []  # each episode flown again by the lagging simulator under its recorded actions
    for e in range(data.n_episodes):
        states, observations, actions = data.episode(e)
        episodes.append((states, open_loop(truth, observations[0], actions), actions))
    lagging = Dataset.from_episodes(episodes, data.meta.replace(end_reasons=()))
    instant = make_model("physics", "crazyflie", data.variables)
    instant.fit(lagging)
    # the flights carry the lag from row to row: a window of 6 commands leaves the start's thrust
    # within 0.5^5 of the command changes
    model = make_model("physics", "crazyflie", data.variables, history=6, identify="roll_torque,motor_tau")
    fitted = model.fit(lagging)
    assert fitted["identified"]["motor_tau"] == 0.03
    assert fitted["identified"]["roll_torque"] == pytest.approx(1.0, abs=0.02)
    assert one_step(model, lagging)["nmse"]["gx"] < 0.01 < one_step(instant, lagging)["nmse"]["gx"]
    with pytest.raises(ConfigError, match="needs each row's previous command"):
        make_model("physics", "crazyflie", data.variables, motor_tau=0.03)


def test_pwm_goes_through_forster_map_onto_the_rotors_where_the_motors_sit():
    hover = pwm_for(0.027 * 9.81 / 4)
    level = np.zeros((4, 9))
    level[:, 8] = 9.81
    u = np.full((4, 4), hover)
    u[1, 2:] += 3000  # M3, M4: the left side (+y) pushes harder -> roll accelerates positively
    u[2, [0, 3]] += 3000  # M1, M4: the front pushes harder -> nose up, negative pitch acceleration
    u[3, :] = pwm_for(0.01)  # far below hover: the robot falls, the accelerometer reads little
    data = pwm_rows(level, u)
    model = make_model("physics", "crazyflie", IMU)
    model.fit(data)
    assert model.action_unit == "pwm"
    nxt = dict(zip(IMU, predict(model, data).T))
    assert nxt["az"][0] == pytest.approx(9.81, rel=2e-3) and abs(nxt["gx"][0]) < 1e-9
    assert nxt["gx"][1] > 0.5 and abs(nxt["gy"][1]) < 1e-9
    assert nxt["gy"][2] < -0.5 and abs(nxt["gx"][2]) < 1e-9
    assert nxt["az"][3] == pytest.approx(4 * 0.01 / 0.027, rel=2e-3)


def test_rows_before_take_off_rest_on_the_floor():
    rest = np.zeros((2, 9))
    rest[:, 8] = 9.81
    rest[:, 4] = 0.03  # the estimator's pitch on the ground: not level, yet the robot stays put
    u = np.full((2, 4), pwm_for(0.02))
    data = pwm_rows(rest, u, {"airborne": np.array([0.0, 1.0]), "dt": np.array([0.04, 0.04])})
    model = make_model("physics", "crazyflie", IMU)
    model.fit(data)
    assert set(model.channels) == {"dt", "airborne"}
    grounded, flying = predict(model, data)
    assert grounded[8] == pytest.approx(9.81, abs=0.05)  # the floor holds it up
    assert grounded[4] == pytest.approx(0.03, abs=1e-4)  # and it does not tip over
    assert flying[8] == pytest.approx(4 * 0.02 / 0.027, rel=0.01)  # in the air it sinks


def test_each_row_is_integrated_for_its_logged_duration():
    level = np.zeros((2, 9))
    level[:, 0] = 1.0  # rolling at 1 rad/s
    u = np.full((2, 4), pwm_for(0.027 * 9.81 / 4))
    data = pwm_rows(level, u, {"dt": np.array([0.02, 0.06])})
    model = make_model("physics", "crazyflie", IMU)
    model.fit(data)
    roll = predict(model, data)[:, 3]
    np.testing.assert_allclose(roll, [0.02, 0.06], rtol=1e-3)


def test_physics_refuses_other_variables():
    with pytest.raises(ConfigError, match="predicts the 12-state and IMU variables"):
        make_model("physics", "crazyflie", ("gx", "rpm"))
    with pytest.raises(ConfigError, match="identify names unknown parameter"):
        make_model("physics", "crazyflie", IMU, identify="mass")


def test_physics_flies_ionocraft_commands_through_the_formats_assumed_map():
    """The lambert-sas Ionocraft map (mjlearn.data.lambert_sas): four thrusters at the command of the
    hover thrust hold a level Ionocraft still; thruster 3 (front left, +x +y) raised rolls it
    positive and pitches it negative, as its place in eq. (6) says."""
    a2, a1, a0 = pwm_map("ionocraft").thrust
    hover = load_robot("ionocraft").hover_thrust[0]
    command = (-a1 + np.sqrt(a1 * a1 - 4 * a2 * (a0 - hover))) / (2 * a2)
    level = np.zeros((2, 9))
    level[:, IMU.index("az")] = 9.81
    u = np.full((2, 4), command)
    u[1, 2] += 100.0
    data = pwm_rows(level, u)
    meta = data.meta.replace(robot="ionocraft", control_dt=0.001, action_range=(0.0, 3000.0))
    data = Dataset(data.states, data.observations, data.actions, data.lengths, meta)
    model = make_model("physics", "ionocraft", IMU)
    model.fit(data)
    gyro = predict(model, data)[:, :3]
    assert np.all(np.abs(gyro[0]) <= 1e-9 * np.abs(gyro[1, 0]))
    assert gyro[1, 0] > 0 > gyro[1, 1]


def test_residual_learns_what_the_simulator_misses(tmp_path):
    data = flight("crazyflie", episodes=12, steps=80, obs="imu")
    truth = make_model("physics", "crazyflie", data.variables)
    truth.fit(data)
    truth.gains.update(roll_torque=0.5, pitch_torque=0.5)  # the "real" robot: half the MJCF's torques
    episodes = []
    for e in range(data.n_episodes):
        states, observations, actions = data.episode(e)
        rows = [observations[0]]
        for t in range(actions.shape[0]):  # its own trajectory under the recorded actions
            rows.append(
                truth.predict(torch.as_tensor(rows[-1][None]), torch.as_tensor(actions[t : t + 1])).numpy()[0]
            )
        episodes.append((states, np.stack(rows), actions))
    real = Dataset.from_episodes(episodes, data.meta.replace(end_reasons=()))
    train, validation, test = real.split((0.7, 0.1, 0.2), seed=0)
    physics = make_model("physics", "crazyflie", real.variables)
    physics.fit(train)
    residual = make_model(
        "residual", "crazyflie", real.variables, identify="", learner="mlp", epochs=60, hidden=64
    )
    residual.fit(train, validation)
    gyro = lambda m: np.mean([one_step(m, test)["nmse"][v] for v in ("gx", "gy")])  # noqa: E731
    assert gyro(physics) > 0.05 and gyro(residual) < 0.3 * gyro(physics)
    path = residual.save(tmp_path / "residual.pt")
    back = load_model(path)
    x, u = torch.as_tensor(test.observations[:5]), torch.as_tensor(test.actions[:5])
    torch.testing.assert_close(back.predict(x, u), residual.predict(x, u))


def test_mpc_and_concatenation_refuse_pwm_data():
    data = pwm_rows(np.zeros((3, 9)) + [0, 0, 0, 0, 0, 0, 0, 0, 9.81], np.full((3, 4), 30000.0))
    model = make_model("lstsq", "crazyflie", IMU)
    model.fit(data)
    with pytest.raises(ModelFileError, match="trained on actions in pwm"):
        LearnedDynamics(model)
    simulated = flight("crazyflie", episodes=2, steps=5, obs="imu")
    logged = Dataset(
        *(getattr(simulated, a) for a in ("states", "observations", "actions", "lengths")),
        simulated.meta.replace(action_unit="pwm"),
    )
    with pytest.raises(DatasetError, match="different action_unit"):
        simulated.concatenate(logged)
    with pytest.raises(DatasetError, match="needs actions that are thrusts in newtons"):
        data.meta.require_newtons("the mixer")
    assert load_robot("crazyflie").ctrl_high[0] < pwm_map("crazyflie").thrust_newtons(
        65535.0
    )  # the MJCF caps thrust
