"""No privileged channel: on a realistic variant every controller decides on what the robot's sensors
give. Changing the true state (and the simulator's state) after the sensors have read it changes no
decision of the PID, the exploration PID, the LQR, MPC on a learned model or a policy; it does
change the oracle MPC's, which plans on the simulator's truth and says so."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch
from model_data import one_torch_thread  # noqa: F401  (fixture)

from mjlearn import suite
from mjlearn.controllers.lqr import HoverModel, LQRConfig, LQRController
from mjlearn.controllers.policy import Policy, PolicyConfig, PolicyController
from mjlearn.controllers.registry import make_controller
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import make_dynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.policies.imitation import fit_policy
from mjlearn.policies.starts import StartSampler
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import BaseCallback, PrivilegedObservationError, run_episode
from mjlearn.sim.sensors import ObservationModel
from mjlearn.suite.objectives import make_objective

ROBOT = load_robot("crazyflie_real")
TRUTH = ("state", "gyro", "accelerometer", "orientation", "physics", "physics_params")  # no sensor's


class _Corrupt(BaseCallback):
    """Moves every true entry of each observation once the sensors have read it (in place: the
    controller is handed these very arrays)."""

    def on_episode_start(self, env, observation) -> None:
        self._move(observation)

    def after_control_step(self, transition) -> None:
        self._move(transition.next_observation)

    @staticmethod
    def _move(observation) -> None:
        for key in TRUTH:
            observation[key][...] = observation[key] + 0.01


class _Decisions:
    """Records what the controller it wraps decides (and is as privileged as it)."""

    def __init__(self, controller):
        self.controller, self.actions = controller, []
        self.privileged = getattr(controller, "privileged", False)

    def reset(self) -> None:
        self.controller.reset()

    def act(self, observation) -> np.ndarray:
        self.actions.append(np.array(self.controller.act(observation)))
        return self.actions[-1]


def _decisions(make, corrupt: bool, obs: str = "full") -> np.ndarray:
    """The decisions of a fresh controller over (at most) 15 steps of crazyflie_real from one start."""
    env = suite.load("crazyflie_real", "hover", task_kwargs={"random": 4})
    controller = _Decisions(make())
    run_episode(
        env,
        controller,
        [_Corrupt()] if corrupt else [],
        seconds=15 * ROBOT.control_dt,
        observer=ObservationModel.for_robot(ROBOT, obs),
        observer_seed=9,
        estimator=ObservationModel.for_robot(ROBOT),
    )
    return np.array(controller.actions)


@functools.cache
def _fitted():
    """Least squares on a few random-exploration episodes of crazyflie_real."""
    data, _ = collect(CollectConfig(robot="crazyflie_real", controller="random", episodes=4, steps=20))
    model = make_model("lstsq", robot="crazyflie_real", variables=data.variables)
    model.fit(data)
    return model


def _mpc(dynamics) -> MPCController:
    planner = make_planner("mppi", ROBOT, samples=32, horizon=4, seed=0)
    return MPCController(ROBOT, dynamics, planner, make_objective("hover", ROBOT, STATE_NAMES))


def _learned_mpc() -> MPCController:
    return _mpc(make_dynamics(_fitted(), ROBOT))


def _learned_lqr() -> LQRController:
    """The LQR on the fit (the stack's `--controller lqr --model lstsq`)."""
    model, target = _fitted(), np.array([0.0, 0.0, ROBOT.param("hover_height")])
    hover = HoverModel.from_delta_model(*(t.numpy() for t in (model.A, model.B, model.c)), ROBOT, target)
    return LQRController(ROBOT, hover, target, LQRConfig(offset_window=10))


def _policy() -> PolicyController:
    """A policy fitted a few steps to thrusts that lean against roll and pitch."""
    starts = StartSampler(ROBOT, "hover", STATE_NAMES, None, seed=0).sample(256)
    policy = Policy(ROBOT, STATE_NAMES, PolicyConfig(hidden=8))
    policy.normalise_on(starts)
    labels = ROBOT.hover_thrust + 0.01 * starts[:, [6, 7, 6, 7]] * np.array([1.0, 1.0, -1.0, -1.0])
    fit_policy(
        policy, starts, labels, steps=20, batch_size=64, lr=1e-2, generator=torch.Generator().manual_seed(0)
    )
    return PolicyController(policy)


def _oracle_mpc() -> MPCController:
    return _mpc(make_dynamics("oracle", ROBOT, oracle_threads=1))


CONTROLLERS = {
    "pid": lambda: make_controller("pid", ROBOT),
    "pid-noise": lambda: make_controller("pid-noise", ROBOT, seed=2),
    "lqr on lstsq": _learned_lqr,
    "mpc on lstsq": _learned_mpc,
    "policy": _policy,
}


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_moving_the_true_state_after_the_sensors_read_it_changes_no_decision(name):
    honest, moved = (_decisions(CONTROLLERS[name], corrupt) for corrupt in (False, True))
    assert len(honest) >= 5 and np.ptp(honest, axis=0).max() > 0  # it flew, and decided on what it saw
    np.testing.assert_array_equal(moved, honest)


def test_the_exploration_pid_beside_an_imu_data_set_reads_the_robots_own_sensors():
    """--obs imu holds no altitude: the explorer flies on the robot's full-state sensors (`estimate`)."""
    make = CONTROLLERS["pid-noise"]
    np.testing.assert_array_equal(_decisions(make, True, obs="imu"), _decisions(make, False, obs="imu"))
    data, _ = collect(
        CollectConfig(robot="crazyflie_real", controller="pid-noise", episodes=2, steps=10, obs="imu")
    )
    assert data.n_transitions == 20


def test_the_oracle_mpc_says_it_is_privileged_and_plans_on_the_truth():
    controller = _oracle_mpc()
    assert controller.privileged and not _learned_mpc().privileged
    assert not np.array_equal(_decisions(_oracle_mpc, True), _decisions(_oracle_mpc, False))


class _ReadsTheState:
    def reset(self) -> None:
        pass

    def act(self, observation) -> np.ndarray:
        return ROBOT.hover_thrust + 0.0 * observation["state"][0]


def test_reading_the_true_state_of_a_realistic_robot_is_refused_and_of_an_ideal_one_allowed():
    env = suite.load("crazyflie_real", "hover", task_kwargs={"random": 0})
    with pytest.raises(PrivilegedObservationError, match="'state', which no sensor of crazyflie_real gives"):
        run_episode(env, _ReadsTheState(), seconds=ROBOT.control_dt)
    ideal = suite.load("crazyflie", "hover", task_kwargs={"random": 0})  # exact sensors: the state is read
    assert run_episode(ideal, _ReadsTheState(), seconds=0.1).end_reason == "time_limit"
