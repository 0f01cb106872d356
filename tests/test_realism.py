"""Realistic robots (crazyflie_real, ionocraft_real): motor lag, control latency, IMU rate, noise and
bias, per-episode randomised physics, against analytic values in MuJoCo directly and through the loop."""

from __future__ import annotations

import json
import re

import mujoco
import numpy as np
import pytest
import torch
from rounding import sum_rounding

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn import suite
from mjlearn.controllers.registry import make_controller
from mjlearn.data import Dataset
from mjlearn.errors import RobotSpecError
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.mpc.dynamics import make_dynamics
from mjlearn.robots import MODELS_XML, available_robots, load_robot
from mjlearn.robots.params import REALISM_KEYS
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim import loop as loop_module
from mjlearn.sim.loop import ActionPipeline, BaseCallback, run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.sim.sensors import IMU_NAMES, ObservationModel, robot_sensors

VARIANTS = ("crazyflie_real", "ionocraft_real")
IDEAL = {"crazyflie_real": "crazyflie", "ionocraft_real": "ionocraft"}


def test_variants_are_shipped_beside_the_ideal_robots_which_stay_ideal():
    assert set(VARIANTS) | set(IDEAL.values()) <= set(available_robots())
    for name in IDEAL.values():
        robot = load_robot(name)
        assert robot.is_ideal and robot.control_latency == 0 and not np.any(robot.motor_tau)
        assert all(not any(robot.params[key]) for key in REALISM_KEYS)
    for name in VARIANTS:
        assert not load_robot(name).is_ideal


@pytest.mark.parametrize("name", VARIANTS)
def test_variant_has_the_ideal_robots_body(name):
    """Same mass, inertia, sites, gears and thrust range: the variants differ only in their realism."""
    real, ideal = load_robot(name), load_robot(IDEAL[name])
    assert real.mass == ideal.mass and real.physics_dt == ideal.physics_dt
    np.testing.assert_array_equal(real.inertia, ideal.inertia)
    np.testing.assert_array_equal(real.mixer, ideal.mixer)
    np.testing.assert_array_equal(real.hover_thrust, ideal.hover_thrust)
    np.testing.assert_array_equal(real.ctrl_high, ideal.ctrl_high)
    model = real.model()
    np.testing.assert_array_equal(real.motor_tau, model.actuator_dynprm[:, 0])  # read, never retyped
    assert np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_FILTER)


@pytest.mark.parametrize("name", VARIANTS)
def test_hover_keyframe_is_still_an_equilibrium(name):
    robot = load_robot(name)
    model = robot.model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    np.testing.assert_allclose(data.act, robot.hover_thrust, rtol=1e-12)  # motors at steady state
    mujoco.mj_forward(model, data)
    assert np.abs(data.qacc).max() < 1e-9 * robot.gravity
    for _ in range(round(0.5 / robot.physics_dt)):  # and it stays there: the lag changes nothing
        mujoco.mj_step(model, data)
    assert np.abs(data.qvel).max() < 1e-9


@pytest.mark.parametrize("name", VARIANTS)
def test_thrust_step_reaches_1_minus_1_over_e_after_one_time_constant(name):
    """First-order lag: a commanded step from hover to full thrust is 63.2 % of the way after tau."""
    robot = load_robot(name)
    model = robot.model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    model.opt.gravity[:] = 0.0  # keep the body from falling out of the way of a long test
    start, target = robot.hover_thrust[0], robot.ctrl_high[0]
    data.ctrl[0] = target
    tau = robot.motor_tau[0]
    forces = [start]
    while len(forces) * robot.physics_dt <= tau + robot.physics_dt:
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        forces.append(data.actuator_force[0])
    at_tau = np.interp(tau, np.arange(len(forces)) * robot.physics_dt, forces)  # tau: any multiple of dt
    reached = (at_tau - start) / (target - start)
    assert reached == pytest.approx(1 - np.exp(-1), rel=0.02)
    assert data.actuator_force[1] == pytest.approx(start, rel=1e-12)  # the others still at hover


class _Probe:
    """Hover, except one marked action at one control step."""

    def __init__(self, robot, step: int):
        self.robot, self.step = robot, step

    def reset(self):
        self.t = 0

    def act(self, observation):
        self.t += 1
        marked = self.t - 1 == self.step
        return self.robot.hover_thrust * (1.1 if marked else 1.0)


class _CtrlLog(BaseCallback):
    wants_physics_steps = True

    def __init__(self):
        self.ctrl, self.applied = [], []

    def after_physics_step(self, physics):
        self.ctrl.append(physics.data.ctrl.copy())

    def after_control_step(self, transition):
        self.applied.append(transition.applied)


@pytest.mark.parametrize("name", VARIANTS)
def test_an_action_decided_at_step_t_acts_first_at_t_plus_latency(name):
    env = suite.load(name, "hover", task_kwargs={"random": 0})
    robot = env.task.robot
    latency, decided = robot.control_latency, 3
    assert latency >= 1
    log = _CtrlLog()
    run_episode(env, _Probe(robot, decided), [log], seconds=8 * robot.control_dt)
    marked = [t for t, a in enumerate(log.applied) if not np.allclose(a, robot.hover_thrust)]
    assert marked == [decided + latency]
    ctrl = np.array(log.ctrl).reshape(8, robot.n_substeps, 4)  # what MuJoCo integrated, per physics step
    first = decided + latency
    np.testing.assert_allclose(ctrl[first], np.broadcast_to(robot.hover_thrust * 1.1, (robot.n_substeps, 4)))
    assert np.allclose(ctrl[:first], robot.hover_thrust) and np.allclose(
        ctrl[first + 1 :], robot.hover_thrust
    )


def test_observations_carry_the_pending_actions_in_the_order_they_act():
    pipeline = ActionPipeline(2, np.zeros(4))
    assert pipeline.pending(0).shape == (2, 4) and not pipeline.pending(0).any()
    applied = [pipeline.push(t, np.full(4, t + 1.0)) for t in range(4)]
    assert [a[0] for a in applied] == [0.0, 0.0, 1.0, 2.0]  # decided at t, acting at t + 2
    np.testing.assert_array_equal(pipeline.pending(4)[:, 0], [3.0, 4.0])
    assert ActionPipeline(0, np.zeros(4)).pending(7).shape == (0, 4)


def test_compute_delay_lands_slow_decisions_whole_control_steps_late(monkeypatch):
    """A decision that takes 2.5 control periods of (here simulated) wall time acts 2 steps later."""
    env = suite.load("crazyflie", "hover", task_kwargs={"random": 0})
    robot = env.task.robot
    clock = iter(np.arange(0.0, 1e3, 2.5 * robot.control_dt))  # each call 2.5 periods on: each act takes 2.5
    monkeypatch.setattr(loop_module.time, "perf_counter", lambda: next(clock))
    log = _CtrlLog()
    record = run_episode(env, _Probe(robot, 1), [log], seconds=6 * robot.control_dt, compute_delay=True)
    marked = [t for t, a in enumerate(log.applied) if np.allclose(a, robot.hover_thrust * 1.1)]
    assert marked == [3]  # decided at 1, latency 0, 2 whole periods late; step 4's decision replaces it
    assert record.late_actions == 6


def test_imu_holds_its_reading_between_samples_at_imu_rate():
    robot = load_robot("ionocraft_real")
    rate = robot.param("imu_rate")
    observer = ObservationModel.for_robot(robot, "imu")
    assert observer.rate_hz == rate == 100.0
    observer.reset(0)
    times = np.arange(400) * robot.physics_dt  # every physics step over 40 ms
    truth = {
        "accelerometer": np.cumsum(np.ones((400, 3)), axis=0),
        "gyro": np.cumsum(np.ones((400, 3)), axis=0),
        "orientation": np.tile([1.0, 0.0, 0.0, 0.0], (400, 1)),
    }
    measured = observer.measure(truth, times)
    sample = np.floor(times * rate + 1e-9).astype(int)
    noise = np.asarray(robot_sensors(robot, "imu")["noise"][:3])
    for k in np.unique(sample):
        rows = measured[sample == k]
        assert np.all(rows == rows[0])  # held over the whole sample period
        # read at the period's first physics step (the truth grows by 1 a step): that step's truth,
        # the episode's bias and one reading's noise, far from the next step's truth
        error = rows[0, :3] - truth["accelerometer"][sample == k][0] - observer.bias[:3]
        assert np.all(np.abs(error) < 5 * noise), (k, error)
    assert len(np.unique(measured[:, 0])) == len(np.unique(sample))  # and a fresh reading each period


def _at_rest(n: int) -> dict[str, np.ndarray]:
    """n task observations of a robot at rest at the origin, level: every sensor's true value is 0."""
    return {
        "state": np.zeros((n, 12)),
        "accelerometer": np.zeros((n, 3)),
        "gyro": np.zeros((n, 3)),
        "orientation": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
    }


@pytest.mark.parametrize("name", VARIANTS)
@pytest.mark.parametrize("spec", ["imu", "full"])
def test_sensor_noise_has_the_configured_std_and_a_constant_bias_per_episode(name, spec):
    robot = load_robot(name)
    sensors = robot_sensors(robot, spec)
    observer = ObservationModel(spec, sensors["noise"], None, sensors["bias"])
    n = 20_000
    truth = _at_rest(n)
    biases = []
    for episode in range(3):
        observer.reset(episode)
        error = observer.measure(truth, np.arange(n) * robot.control_dt)
        noisy = np.asarray(sensors["noise"]) > 0
        np.testing.assert_allclose(error.std(axis=0)[noisy], np.asarray(sensors["noise"])[noisy], rtol=0.1)
        np.testing.assert_allclose(error.mean(axis=0), observer.bias, atol=4 * max(sensors["noise"]) / n**0.5)
        half = n // 2  # constant within the episode: both halves carry the same offset
        np.testing.assert_allclose(
            error[:half].mean(axis=0), error[half:].mean(axis=0), atol=6 * max(sensors["noise"]) / half**0.5
        )
        biases.append(np.array(observer.bias, dtype=float) * np.ones(len(observer.variables)))
    if spec == "imu":  # raw IMU readings carry the data sheet's offset, drawn afresh per episode
        assert not np.allclose(biases[0], biases[1])
        assert observer.variables == IMU_NAMES
    else:  # the lab's full state: gyro bias calibrated out
        assert observer.variables == STATE_NAMES and not np.any(biases)
    many = ObservationModel(spec, 0.0, None, sensors["bias"])
    draws = []
    for seed in range(2000):
        many.reset(seed)
        draws.append(np.broadcast_to(many.bias, (len(many.variables),)))
    biased = np.asarray(sensors["bias"]) > 0
    np.testing.assert_allclose(np.std(draws, axis=0)[biased], np.asarray(sensors["bias"])[biased], rtol=0.1)


@pytest.mark.parametrize("name", VARIANTS)
@pytest.mark.parametrize("spec", ["imu", "full"])
def test_attitude_readings_carry_the_onboard_filters_low_passed_error(name, spec):
    robot = load_robot(name)
    sensors = robot_sensors(robot, spec)
    observer = ObservationModel.for_robot(robot, spec)
    attitude_filter = observer.attitude_filter
    assert attitude_filter is not None and attitude_filter.tau == robot.param("attitude_filter_tau") > 0
    n = 40_000
    truth = _at_rest(n)
    observer.reset(0)
    error = observer.measure(truth, np.arange(n) * robot.control_dt)
    angles = [observer.variables.index(v) for v in ("roll", "pitch", "yaw")]
    others = [i for i in range(len(observer.variables)) if i not in angles]
    raw = np.asarray(sensors["noise"])
    expected = attitude_filter.stationary_std(raw[angles])
    assert np.all(expected < raw[angles] / 3)  # the filter removes most of the readings' noise
    np.testing.assert_allclose(error[:, angles].std(axis=0), expected, rtol=0.1)
    # correlated over tau: one control step keeps alpha^(steps per reading) of the error
    keep = attitude_filter.alpha ** (robot.control_dt / attitude_filter.period)
    for column in angles:
        lag1 = np.corrcoef(error[:-1, column], error[1:, column])[0, 1]
        assert lag1 == pytest.approx(keep, abs=0.02)
    np.testing.assert_allclose(error[:, others].std(axis=0), raw[others], rtol=0.1)  # the rest: white
    assert observer.config()["attitude_filter"] == {
        "tau": attitude_filter.tau,
        "period": attitude_filter.period,
    }
    assert ObservationModel.for_robot(load_robot(IDEAL[name]), spec).attitude_filter is None


@pytest.mark.parametrize("name", VARIANTS)
def test_randomised_physics_is_seeded_within_range_and_differs_between_episodes(name):
    env = suite.load(name, "hover")
    robot = env.task.robot
    nominal = robot.model()
    draws = []
    for seed in (0, 1, 2, 0):
        env.task.seed(seed)
        env.reset()
        draw = env.task.physics_draw
        draws.append(draw)
        for key, factors in (
            ("mass_range", [draw.mass]),
            ("inertia_range", [draw.inertia]),
            ("thrust_gain_range", draw.thrust_gain),
            ("motor_tau_range", draw.motor_tau),
        ):
            low, high = robot.params[key]
            assert all(1 + low <= f <= 1 + high for f in factors), key
        model = env.physics.model.ptr
        body = model.body(robot.body).id
        assert model.body_mass[body] == pytest.approx(nominal.body_mass[body] * draw.mass, rel=1e-12)
        np.testing.assert_allclose(model.body_inertia[body], nominal.body_inertia[body] * draw.inertia)
        np.testing.assert_allclose(model.actuator_gainprm[:, 0], draw.thrust_gain)
        np.testing.assert_allclose(model.actuator_dynprm[:, 0], robot.motor_tau * draw.motor_tau)
        # and MuJoCo flies it: at the nominal hover thrust the drawn robot accelerates by
        # sum(gain_i * hover_i) / (m * mass factor) - g, straight up when level
        data = env.physics.data.ptr
        data.qpos[3:7], data.qvel[:] = (1.0, 0.0, 0.0, 0.0), 0.0
        mujoco.mj_forward(model, data)
        lift = np.dot(draw.thrust_gain, robot.hover_thrust) / (robot.mass * draw.mass)
        assert data.qacc[2] == pytest.approx(lift - robot.gravity, abs=1e-9 * robot.gravity)
    assert draws[0] == draws[3]  # seeded
    assert len({draws[0], draws[1], draws[2]}) == 3  # different per episode
    np.testing.assert_array_equal(env.reset().observation["physics_params"].shape, (10,))


def test_physics_draws_are_recorded_per_episode_and_survive_files(tmp_path):
    data, _ = collect(CollectConfig(robot="crazyflie_real", controller="random", episodes=3, steps=5))
    draws = data.meta.physics_draws
    assert len(draws) == 3 and len({d["mass"] for d in draws}) == 3
    assert (
        set(draws[0]) == {"mass", "inertia", "thrust_gain", "motor_tau"} and len(draws[0]["motor_tau"]) == 4
    )
    loaded = Dataset.load(data.save(tmp_path / "d.npz"))
    assert loaded.meta.physics_draws == draws
    assert loaded.select([2, 0]).meta.physics_draws == (draws[2], draws[0])
    assert data.concatenate(data).meta.physics_draws == draws * 2
    ideal, _ = collect(CollectConfig(robot="crazyflie", controller="random", episodes=2, steps=5))
    assert ideal.meta.physics_draws == ()  # nothing randomised, nothing recorded


@pytest.mark.parametrize("obs", ["full", "imu"])
def test_fast_path_flies_the_loops_variant_episodes(obs):
    """Lag, latency, the per-episode physics and the sensors: the batched path gives the loop's data."""
    config = dict(robot="crazyflie_real", controller="random", episodes=4, steps=12, obs=obs, seed=3)
    loop, _ = collect(CollectConfig(**config))
    fast, _ = collect(CollectConfig(**config, fast=True, sim_threads=2))
    for key in ("states", "observations", "actions", "lengths"):
        np.testing.assert_array_equal(getattr(loop, key), getattr(fast, key), err_msg=key)
    assert loop.meta.physics_draws == fast.meta.physics_draws
    assert loop.meta.observation["bias"] == fast.meta.observation["bias"] and any(
        loop.meta.observation["noise"]
    )


@pytest.mark.parametrize("name", VARIANTS)
def test_oracle_predicts_the_variant_exactly_from_the_true_state(name):
    """Activations, the episode's physics draw and the pending actions: the oracle's prediction of a
    candidate is what the robot then does (it stays the upper bound)."""
    env = suite.load(name, "hover", task_kwargs={"random": 3})
    robot = env.task.robot
    oracle = make_dynamics("oracle", robot, oracle_threads=1)
    observations, actions, states = [], [], []

    class Log(BaseCallback):
        def on_episode_start(self, env_, observation):
            observations.append(observation)
            states.append(observation["state"])

        def after_control_step(self, transition):
            observations.append(transition.next_observation)
            actions.append(transition.action)
            states.append(transition.next_observation["state"])

    controller = make_controller("random", robot, seed=1)
    run_episode(env, controller, [Log()], seconds=20 * robot.control_dt)
    states, actions, latency, horizon = np.array(states), np.array(actions), robot.control_latency, 8
    for t in (0, 6):
        oracle.observe(observations[t])
        candidate = torch.from_numpy(actions[t : t + horizon][None])
        predicted = oracle.trajectories(torch.zeros(12), candidate).states[0].numpy()
        # candidate action k acts in step t + latency + k; the state after it is states[t + latency + k + 1]
        flown = states[t + latency + 1 : t + latency + 1 + horizon]
        # the same MuJoCo steps from the same state: one rounding per step at most
        atol = sum_rounding(flown, terms=horizon)
        np.testing.assert_allclose(predicted[: len(flown)], flown, rtol=0, atol=atol)


def _broken(tmp_path, name: str, pattern: str, replacement: str):
    text = (MODELS_XML / f"{name}.xml").read_text()
    text = text.replace('file="common/scene.xml"', f'file="{MODELS_XML / "common" / "scene.xml"}"')
    changed = re.sub(pattern, replacement, text, count=1)
    assert changed != text, pattern
    path = tmp_path / f"broken_{name}.xml"
    path.write_text(changed)
    return path


@pytest.mark.parametrize(
    ("pattern", "replacement", "message"),
    [
        (r'dynprm="[^"]*"', 'dynprm="-0.01"', r"broken_crazyflie_real.xml: actuator 'thrust_1' dynprm"),
        (
            r'name="control_latency" data="[^"]*"',
            'name="control_latency" data="-1"',
            r"broken_crazyflie_real.xml: <numeric name='control_latency'> must be a whole number",
        ),
        (
            r'name="control_latency" data="[^"]*"',
            'name="control_latency" data="1.5"',
            r"<numeric name='control_latency'> must be a whole number",
        ),
        (
            r'name="mass_range" data="[^"]*"',
            'name="mass_range" data="0.05 -0.05"',
            r"broken_crazyflie_real.xml: <numeric name='mass_range'> must be \(min, max\) with min <= max",
        ),
        (
            r'name="imu_rate" data="[^"]*"',
            'name="imu_rate" data="300"',
            r"<numeric name='imu_rate'> must have a period that is a whole number of physics steps",
        ),
        (
            r'name="gyro_noise" data="[^"]*"',
            'name="gyro_noise" data="0.1 -0.1 0.1"',
            r"<numeric name='gyro_noise'> must be >= 0",
        ),
        (
            r'name="attitude_filter_tau" data="[^"]*"',
            'name="attitude_filter_tau" data="-0.5"',
            r"broken_crazyflie_real.xml: <numeric name='attitude_filter_tau'> must be >= 0",
        ),
        (
            r'name="accel_bias" data="[^"]*"',
            'name="accel_bias" data="0.1 0.1"',
            r"<numeric name='accel_bias'> needs 3 values",
        ),
    ],
)
def test_bad_realism_values_are_refused_in_one_line_naming_key_and_file(
    tmp_path, pattern, replacement, message
):
    path = _broken(tmp_path, "crazyflie_real", pattern, replacement)
    with pytest.raises(RobotSpecError, match=message) as error:
        load_robot(path)
    assert "\n" not in str(error.value)


def test_varying_a_time_constant_needs_lagging_motors(tmp_path):
    text = (MODELS_XML / "crazyflie.xml").read_text()
    text = text.replace('file="common/scene.xml"', f'file="{MODELS_XML / "common" / "scene.xml"}"')
    text = text.replace("</custom>", '<numeric name="motor_tau_range" data="-0.1 0.1"/>\n  </custom>')
    path = tmp_path / "quad.xml"
    path.write_text(text)
    with pytest.raises(RobotSpecError, match="motor_tau_range.*no filter dynamics"):
        load_robot(path)


def test_recorder_keeps_decided_actions_and_the_loop_reports_them(tmp_path):
    """The dataset holds each step's decision (a robot's log); with latency it acted later."""
    env = suite.load("crazyflie_real", "hover", task_kwargs={"random": 0})
    robot = env.task.robot
    recorder, log = Recorder(), _CtrlLog()
    run_episode(env, _Probe(robot, 2), [recorder, log], seconds=6 * robot.control_dt)
    actions = recorder.dataset().actions
    assert np.allclose(actions[2], robot.hover_thrust * 1.1) and np.allclose(
        log.applied[3], robot.hover_thrust * 1.1
    )


@pytest.mark.parametrize(("name", "seconds"), [("crazyflie_real", 0.6), ("ionocraft_real", 0.3)])
def test_mpc_flies_each_variant_on_its_stack_defaults(tmp_path, name, seconds):
    """A short oracle flight: the stack's per-variant defaults are resolved, written and flown."""
    from mjlearn.experiments.config import RunConfig
    from mjlearn.experiments.run import run_experiment

    metrics = run_experiment(
        RunConfig(robot=name, model="oracle", seconds=seconds, video=False, sim_threads=1), tmp_path
    )
    assert metrics["success"] and metrics["seconds_aloft"] == pytest.approx(seconds)
    assert metrics["realtime_factor"] > 0 and metrics["control_latency_steps"] == 1
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["planner"] == "mppi" and config["compute_delay"] is False
    if name == "ionocraft_real":
        assert config["planner_options"] == {"samples": 50, "horizon": 10, "sigma": 2.5e-6}
        assert config["oracle_physics_steps"] == 10 and config["explore_steps"] == 10
    flown = Dataset.load(tmp_path / "flight.npz")
    assert flown.n_episodes == metrics["eval_episodes"] == 3  # the held-out evaluation flights
    assert len(set(map(str, flown.meta.physics_draws))) == 1  # one airframe, recorded with each flight
    assert flown.meta.observation["noise"][0] == load_robot(name).param("mocap_position_noise")


def test_run_flags_reach_the_config():
    from mjlearn.cli import build_parser
    from mjlearn.cli.run import config_from_args

    args = build_parser().parse_args(["run", "--robot", "crazyflie_real", "--compute-delay"])
    config = config_from_args(args)
    assert config.compute_delay and config.planner is None
    resolved = config.resolve()
    assert resolved.planner == "mppi" and resolved.explore_steps == 100
    assert config_from_args(build_parser().parse_args(["run"])).resolve().planner == "random"
