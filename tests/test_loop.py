"""The episode loop: callback order and counts, and what recorders see."""

import numpy as np
import pytest

import mjlearn  # noqa: F401  (sets MUJOCO_GL first)
from mjlearn import suite
from mjlearn.controllers.registry import make_controller
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.sim.recorder import Recorder


class Log(BaseCallback):
    """Writes every call it receives into a shared event list."""

    def __init__(self, events, physics_steps=False):
        self.events, self.wants_physics_steps = events, physics_steps

    def on_episode_start(self, env, observation):
        self.events.append("start")

    def after_control_step(self, transition):
        self.events.append(("control", transition.step))

    def after_physics_step(self, physics):
        self.events.append("physics")

    def on_episode_end(self, record):
        self.events.append(("end", record.steps, record.end_reason))


class LoggedController:
    """The PID hover controller, logging its calls into the same event list."""

    def __init__(self, robot, events):
        self.inner, self.events = make_controller("pid", robot), events

    def reset(self):
        self.events.append("reset")
        self.inner.reset()

    def act(self, observation):
        self.events.append("act")
        return self.inner.act(observation)


@pytest.mark.parametrize("physics_steps", [False, True])
@pytest.mark.parametrize("robot", ["crazyflie", "ionocraft"])
def test_callbacks_in_order_with_counts(robot, physics_steps):
    env = suite.load(robot, "hover", task_kwargs={"random": 0})
    n_sub = env.task.robot.n_substeps
    assert n_sub == round(env.control_timestep() / env.physics.timestep()) == 10
    events = []
    steps = 7
    record = run_episode(
        env,
        LoggedController(env.task.robot, events),
        [Log(events, physics_steps)],
        seconds=steps * env.control_timestep(),
    )
    assert record.steps == steps and record.end_reason == "time_limit"
    per_step = ["act"] + ["physics"] * (n_sub if physics_steps else 0)
    expected = ["reset", "start"]
    for t in range(steps):
        expected += per_step + [("control", t)]
    expected.append(("end", steps, "time_limit"))
    assert events == expected


def test_physics_step_path_flies_the_same_trajectory():
    datasets = []
    for physics_steps in (False, True):
        env = suite.load("crazyflie", "hover", task_kwargs={"random": 3})
        recorder = Recorder()
        controller = make_controller("random", env.task.robot, seed=5)
        run_episode(env, controller, [recorder, Log([], physics_steps)], seconds=0.4)
        datasets.append(recorder.dataset())
    assert np.array_equal(datasets[0].states, datasets[1].states)
    assert np.array_equal(datasets[0].actions, datasets[1].actions)


def test_recorded_transitions_are_the_physics_state_before_and_after_each_step():
    env = suite.load("ionocraft", "hover", task_kwargs={"random": 1})
    before, after = [], []

    class Spy(BaseCallback):
        def on_episode_start(self, env_, observation):
            before.append(env.physics.state())

        def after_control_step(self, transition):
            after.append(env.physics.state())
            assert np.array_equal(transition.observation["state"], before[-1])
            assert np.array_equal(transition.next_observation["state"], after[-1])
            before.append(after[-1])

    recorder = Recorder()
    controller = make_controller("random", env.task.robot, seed=2)
    record = run_episode(env, controller, [Spy(), recorder], seconds=0.02)
    data = recorder.dataset()
    x, u, x_next = data.transitions("states")
    assert record.steps == data.n_transitions == 20
    assert np.array_equal(x, np.stack(before[:-1])) and np.array_equal(x_next, np.stack(after))
    assert np.all(u >= env.task.robot.ctrl_low) and np.all(u <= env.task.robot.ctrl_high)


def test_malformed_action_ends_the_episode_with_a_reason():
    env = suite.load("crazyflie", "hover")

    class NaNController:
        def reset(self):
            pass

        def act(self, observation):
            return np.full(4, np.nan)

    record = run_episode(env, NaNController(), seconds=0.1)
    assert record.steps == 0 and record.end_reason == "invalid_action" and "finite" in record.message
