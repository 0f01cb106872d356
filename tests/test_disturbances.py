"""The disturb task: wind as drag, one push at its time, a payload mid-flight, and the recovery metric."""

from __future__ import annotations

import numpy as np
import pytest
from rounding import EPS

from mjlearn import suite
from mjlearn.controllers.registry import make_controller
from mjlearn.evaluation.flight_metrics import RECOVER_LIMIT_S, recovery
from mjlearn.robots import load_robot
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.suite.disturbances import AIR_DENSITY, DisturbanceConfig, DragModel

CALM = {"gust_std": 0.0, "push_speed": 0.0, "payload_fraction": 0.0}


def _env(seed: int = 0, wind: float | None = None, **disturbance):
    return suite.load(
        "crazyflie", "disturb", task_kwargs={"random": seed, "wind": wind, "disturbance": disturbance}
    )


def test_the_wind_force_is_the_drag_models_at_a_known_air_speed() -> None:
    """Body at (0.3, -0.2, 0.1) m/s in a steady 1.5 m/s wind along x: F = 1/2 rho C_d A |w - v| (w - v)."""
    env = _env(wind=1.5, **CALM)
    env.reset()
    physics, task = env.physics, env.task
    physics.data.qvel[0:3] = (0.3, -0.2, 0.1)
    task.before_step(task.robot.hover_thrust, physics)
    air = np.array([1.5 - 0.3, 0.2, -0.1])
    area = (2.0 * task.robot.size) ** 2
    expected = 0.5 * AIR_DENSITY * 1.0 * area * np.sqrt(air @ air) * air
    body = physics.model.body(task.robot.body).id
    applied = physics.data.xfrc_applied[body, 0:3]
    assert np.allclose(applied, expected, rtol=0, atol=16 * EPS * np.abs(expected).max())
    assert np.array_equal(task.applied_force, applied) and np.all(physics.data.xfrc_applied[body, 3:6] == 0)


def test_drag_is_bounded_by_what_stops_the_body_in_one_step() -> None:
    """Held over a control step, drag cannot reverse the air speed: at 1000 m/s it is m |w - v| / dt."""
    env = _env(wind=0.0, **CALM)
    env.reset()
    robot = env.task.robot
    env.physics.data.qvel[0:3] = (1000.0, 0.0, 0.0)
    env.task.before_step(robot.hover_thrust, env.physics)
    assert (
        DragModel(area=(2 * robot.size) ** 2).force(np.array([-1000.0, 0, 0]))[0]
        < -robot.mass * 1000 / robot.control_dt
    )
    assert env.task.applied_force[0] == pytest.approx(-robot.mass * 1000.0 / robot.control_dt, rel=4 * EPS)


class _Forces(BaseCallback):
    """The disturbance force of every control step, and the time it began."""

    def on_episode_start(self, env, observation) -> None:
        self.task, self.forces, self.times = env.task, [], []

    def after_control_step(self, transition) -> None:
        self.forces.append(self.task.applied_force.copy())
        self.times.append(transition.step * self.task.robot.control_dt)


def test_a_push_is_applied_once_in_the_control_step_that_holds_its_time() -> None:
    env = _env(seed=4, wind=0.0, gust_std=0.0, payload_fraction=0.0)
    robot = env.task.robot
    forces = _Forces()
    controller = make_controller("lqr", robot, target=env.task.target)
    record = run_episode(env, controller, [forces], seconds=5.0)
    push, impulse = env.task.disturbances.push_time, env.task.disturbances.push_impulse
    window = DisturbanceConfig.for_robot(robot).push_window
    assert record.end_reason == "time_limit" and window[0] <= push <= window[1]
    dt = robot.control_dt
    size = np.linalg.norm(forces.forces, axis=1)
    pushed = np.flatnonzero(size > 0.5 * np.linalg.norm(impulse) / dt)  # the rest is still air's drag
    assert len(pushed) == 1 and env.task.disturbances.pushes == 1
    step = int(pushed[0])
    assert forces.times[step] <= push < forces.times[step] + dt
    drag = np.delete(size, step).max()  # the push step's own drag is of the same size
    assert np.linalg.norm(forces.forces[step] - impulse / dt) <= 2 * drag
    speed = DisturbanceConfig.for_robot(robot).push_speed
    assert np.linalg.norm(impulse) == pytest.approx(robot.mass * speed, rel=4 * EPS)


def test_the_payload_adds_its_mass_at_its_time_and_the_next_episode_starts_without_it() -> None:
    env = _env(seed=1, wind=0.0, gust_std=0.0, push_speed=0.0, payload_fraction=0.2, payload_time=0.5)
    robot = env.task.robot
    body = env.physics.model.body(robot.body).id
    masses = []

    class Mass(BaseCallback):
        def after_control_step(self, transition) -> None:
            masses.append(float(env.physics.model.body_mass[body]))

    controller = make_controller("lqr", robot, target=env.task.target)
    run_episode(env, controller, [Mass()], seconds=1.0)
    base = masses[0]
    times = robot.control_dt * np.arange(len(masses))
    assert all(m == base for m, t in zip(masses, times) if t + 0.5 * robot.control_dt < 0.5)
    assert masses[-1] == pytest.approx(1.2 * base, rel=4 * EPS)
    env.reset()
    assert float(env.physics.model.body_mass[body]) == base


def test_the_gusts_are_seeded_by_the_episode_and_have_their_stationary_spread() -> None:
    config = DisturbanceConfig.for_robot(load_robot("crazyflie"))
    first, second = (_env(seed=7) for _ in range(2))
    for env in (first, second):
        env.reset()
        for _ in range(5):
            env.task.before_step(env.task.robot.hover_thrust, env.physics)
    assert np.array_equal(first.task.disturbances.gust, second.task.disturbances.gust)
    rng = np.random.RandomState(0)
    draws = np.array([first.task.disturbances.wind(rng, 0.02)[1] for _ in range(20000)])
    # an OU process stepped exactly keeps its stationary std; 20000 correlated draws (correlation time
    # 25 steps): the std of the sample std is ~ std sqrt(25 / 20000) ~ 4 %
    assert np.std(draws) == pytest.approx(config.gust_std, rel=0.2)


def test_recovery_times_the_return_within_the_bound_after_the_push() -> None:
    dt, bound = 0.02, 0.15
    distance = np.full(200, 0.05)
    distance[100:130] = 0.3  # out for 30 steps after a push at step 99.5
    result = recovery(distance, bound, push_s=99.5 * dt, dt=dt)
    assert result["recover_s"] == pytest.approx(130 * dt - 99.5 * dt, rel=1e-12)
    assert result["recovered"] is (result["recover_s"] <= RECOVER_LIMIT_S)
    assert recovery(np.full(200, 0.05), bound, 1.0, dt)["recover_s"] == 0.0
    never = distance.copy()
    never[150:] = 0.3
    assert recovery(never, bound, 1.0, dt)["recover_s"] == float("inf")
    early = distance.copy()
    early[10] = 0.3  # out before the push: not a recovery
    assert recovery(early, bound, 99.5 * dt, dt)["recovered"] is False


def test_unknown_disturbance_options_are_refused() -> None:
    from mjlearn.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown disturbance options"):
        DisturbanceConfig.for_robot(load_robot("crazyflie"), gust=1.0)


def test_the_scenario_is_reachable_by_plain_task_options_and_given_once() -> None:
    """`wind`, `gust` and `push` (m/s) set the mean wind, the gusts' std and the push's velocity change,
    so `--task-option push=1.0` needs no JSON; the same setting given twice is refused."""
    from mjlearn.errors import ConfigError

    env = suite.load("crazyflie", "disturb", task_kwargs={"random": 2, "wind": 1.5, "gust": 0.1, "push": 1.0})
    config = env.task.disturbances.config
    assert (config.wind, config.gust_std, config.push_speed) == ((1.5, 0.0, 0.0), 0.1, 1.0)
    env.reset()
    robot = env.task.robot
    assert np.linalg.norm(env.task.disturbances.push_impulse) == pytest.approx(robot.mass * 1.0, rel=4 * EPS)
    with pytest.raises(ConfigError, match="give one"):
        suite.load("crazyflie", "disturb", task_kwargs={"push": 1.0, "disturbance": {"push_speed": 2.0}})
