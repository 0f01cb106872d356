"""The episode loop: the only code that steps physics.

It runs episodes of a dm_control task and calls registered callbacks at episode start, before each
control step (the controller chooses the action), after each control step (recorders see the
transition), after each physics step (only when some callback asks for it) and at episode end.
Controllers, recorders, learners and the MPC never step the simulator themselves.

The loop owns time, so it owns latency too: an action decided at control step t acts first in step
t + latency (the robot's `control_latency`; until then the previous action, at first the hover thrust
the task placed, stays applied). With `compute_delay`, a decision that took longer than k control
periods of wall time lands k steps later still, as on a robot whose planner is slower than its control
rate. Each observation carries the actions already decided but not yet applied (`pending_actions`,
(latency, 4), in the order they will act), so a controller that knows the robot can predict through them.

A controller sees only what the robot's sensors give (`controller_view`): the sensors' reading
(`measured`: the observer's, by default the robot file's own full-state sensors), the 12-state as the
robot's sensors give it (`estimate`: `measured` itself when the observer reads the 12-state, else
the `estimator`'s reading), its own pending actions and a tracking task's command (`reference`).
The true state (`state`) joins them on an ideal robot, whose sensors are exact; the simulator's
truth (`physics`, `physics_params`, the raw true IMU) reaches only a controller that says it needs
it (`privileged = True`: the oracle MPC).
Callbacks (recorders, video, metrics: the lab's instruments) see the whole observation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from dm_control.rl import control

from mjlearn.errors import ActionError, ConfigError
from mjlearn.robots.state import STATE_NAMES

END_REASONS = ("time_limit", "tilt", "left_box", "physics_divergence", "invalid_action", "interrupted")


@dataclass(frozen=True)
class EpisodeRecord:
    """What happened in one episode."""

    steps: int  # control steps taken
    seconds: float  # simulated seconds flown
    end_reason: str  # one of END_REASONS
    clipped_actions: int  # control steps whose action was outside the actuator range (and was clipped)
    total_reward: float  # sum of the task's rewards
    message: str = ""  # detail for physics divergence or invalid actions
    late_actions: int = 0  # decisions that landed later than the latency because they took too long


@dataclass(frozen=True)
class Transition:
    """One control step, as recorders see it."""

    observation: Mapping[str, np.ndarray]  # before the step
    action: np.ndarray  # the action decided at this step (as chosen; the task clips it to range)
    next_observation: Mapping[str, np.ndarray]  # after the step
    reward: float  # the task's reward after the step
    step: int  # index of this control step in the episode
    applied: np.ndarray | None = None  # the action that acted in this step (decided `latency` steps ago)


class Controller(Protocol):
    """Chooses actions. `reset` at each episode start; `act` once per control step, on what the robot's
    sensors give (`controller_view`). A controller with a true `privileged` attribute (the oracle MPC)
    is handed the whole observation, the simulator's truth included."""

    def reset(self) -> None: ...

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray: ...


REFERENCE = "reference"  # a tracking task's command: (H + 1, 3) world positions now and next
SENSED = ("measured", "estimate", "pending_actions", REFERENCE)  # what any controller may read
IDEAL_SENSED = (*SENSED, "state")  # on an ideal robot, whose sensors read the true state exactly


class PrivilegedObservationError(KeyError):
    """A controller read what no sensor of the robot gives (the true state of a realistic robot, the
    simulator's state): a bug in that controller, which should read `measured` or `estimate`, or say
    it is privileged."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SensorView(Mapping):
    """The observation as a controller may read it: the `allowed` entries of the loop's observation."""

    def __init__(self, observation: Mapping[str, np.ndarray], allowed: tuple[str, ...], robot: str):
        self._observation, self._allowed, self._robot = observation, allowed, robot

    def __getitem__(self, key: str) -> np.ndarray:
        if key in self._allowed and key in self._observation:
            return self._observation[key]
        if key in self._observation:
            raise PrivilegedObservationError(
                f"a controller read {key!r}, which no sensor of {self._robot} gives: it sees "
                f"{', '.join(k for k in self._allowed if k in self._observation)} (set privileged = True "
                "only for a controller that plans on the simulator's truth, as the oracle MPC does)"
            )
        raise KeyError(key)

    def __iter__(self):
        return (key for key in self._allowed if key in self._observation)

    def __len__(self) -> int:
        return sum(1 for _ in self)


def observation_key(observation: Mapping[str, np.ndarray], sensor: str) -> str:
    """The entry a controller reads by default: the loop's `sensor` entry ("measured", "estimate") in a
    flight, else "state" (a controller called directly on a state, outside the loop)."""
    return sensor if sensor in observation else "state"


def sensed_keys(controller, robot) -> tuple[str, ...] | None:
    """The observation entries `controller` may read on `robot`; None for all of them: a privileged
    controller, or a task without a robot (whose sensors the loop cannot know)."""
    if robot is None or getattr(controller, "privileged", False):
        return None
    return IDEAL_SENSED if robot.is_ideal else SENSED


def controller_view(
    observation: Mapping[str, np.ndarray], sensed: tuple[str, ...] | None, robot
) -> Mapping[str, np.ndarray]:
    """What a controller may read of `observation` on `robot`: the entries `sensed` (its `sensed_keys`,
    decided once an episode: deciding them each step would cost several times the view itself)."""
    return observation if sensed is None else SensorView(observation, sensed, robot.name)


@runtime_checkable
class Callback(Protocol):
    """Sees the episode; every method is optional (see `BaseCallback`)."""

    def on_episode_start(self, env: control.Environment, observation: Mapping[str, np.ndarray]) -> None: ...

    def after_control_step(self, transition: Transition) -> None: ...

    def on_episode_end(self, record: EpisodeRecord) -> None: ...


class BaseCallback:
    """No-op defaults; subclass and override what you need.

    Set `wants_physics_steps = True` (at the latest in `on_episode_start`) and override
    `after_physics_step` to be called after every physics step (this makes the loop step physics one
    step at a time, so it is slower).
    """

    wants_physics_steps = False

    def on_episode_start(self, env: control.Environment, observation: Mapping[str, np.ndarray]) -> None:
        pass

    def after_control_step(self, transition: Transition) -> None:
        pass

    def after_physics_step(self, physics) -> None:
        pass

    def on_episode_end(self, record: EpisodeRecord) -> None:
        pass


class Observer(Protocol):
    """Maps the task's ground-truth observation to what the robot's sensors report."""

    def reset(self, seed: int | None) -> None: ...

    def __call__(self, observation: Mapping[str, np.ndarray], time: float) -> np.ndarray: ...


class ActionPipeline:
    """Decided actions on their way to the actuators: each lands `latency` (+ its compute delay) steps
    after its decision; the latest decision that has landed acts, the one before it is held until then."""

    def __init__(self, latency: int, initial: np.ndarray):
        if not isinstance(latency, int) or isinstance(latency, bool) or latency < 0:
            raise ConfigError(f"latency must be a whole number of control steps >= 0, got {latency!r}")
        self.latency = latency
        self.current = np.asarray(initial, dtype=float).copy()  # what acts until a decision lands
        self._queue: list[tuple[int, int, np.ndarray]] = []  # (step it lands, step decided, action)

    def pending(self, step: int) -> np.ndarray:
        """(latency, 4): the actions that will act in steps step .. step + latency - 1, as known now."""
        rows = []
        for t in range(step, step + self.latency):
            landed = [entry for entry in self._queue if entry[0] <= t]
            rows.append(max(landed, key=lambda entry: entry[1])[2] if landed else self.current)
        return np.array(rows, dtype=float).reshape(self.latency, self.current.size)

    def push(self, step: int, action, delay: int = 0) -> np.ndarray:
        """Add the decision of `step` (landing `delay` steps late) and return the action acting in it."""
        self._queue.append((step + self.latency + delay, step, np.array(action, dtype=float)))
        landed = [entry for entry in self._queue if entry[0] <= step]
        if landed:
            self.current = max(landed, key=lambda entry: entry[1])[2]  # the latest decision wins
            newest = max(entry[1] for entry in landed)
            self._queue = [entry for entry in self._queue if entry[0] > step and entry[1] > newest]
        return self.current


def robot_latency(env: control.Environment) -> int:
    """The task's robot's `control_latency` (0 for tasks without a robot)."""
    robot = getattr(env.task, "robot", None)
    return int(getattr(robot, "control_latency", 0))


def estimator_seed(observer_seed: int | None) -> int | None:
    """The `estimator`'s sensor seed: its own stream beside the observer's (None: fresh entropy)."""
    if observer_seed is None:
        return None
    return int(np.random.SeedSequence(observer_seed, spawn_key=(1,)).generate_state(1)[0])


def _sensors(robot, observer: Observer | None, estimator: Observer | None):
    """(observer, estimator, whether the observer reads the 12-state) the loop measures with: the
    robot's own full-state sensors when no observer is given, no estimator where the observer reads
    the 12-state (`estimate` is `measured` there)."""
    if observer is None and robot is not None:
        from mjlearn.sim.sensors import ObservationModel

        observer = ObservationModel.for_robot(robot, "full")
    reads_state = tuple(getattr(observer, "variables", ())) == STATE_NAMES
    return observer, None if reads_state else estimator, reads_state


def run_episode(
    env: control.Environment,
    controller: Controller,
    callbacks: Sequence[BaseCallback] = (),
    *,
    seconds: float | None = None,
    observer: Observer | None = None,
    observer_seed: int | None = None,
    latency: int | None = None,
    compute_delay: bool = False,
    estimator: Observer | None = None,
) -> EpisodeRecord:
    """Fly one episode of `env` under `controller`, calling `callbacks`; return what happened.

    `seconds` defaults to the environment's `time_limit` (mjlearn.suite environments have one; any
    other dm_control environment needs `seconds`). Each observation gains a "measured" entry, what the
    `observer`'s sensors saw (default: the robot file's own sensors of the 12-state), seeded with
    `observer_seed`, and an "estimate" entry, the 12-state as the robot's sensors give it: "measured"
    when the observer reads the 12-state, else the `estimator`'s reading (the robot's flight
    controller's own sensors beside a data set of other variables; its stream `estimator_seed`).
    The controller reads them through `controller_view`, never the true state of a realistic robot.
    `latency` (control steps from a decision to the step it first acts in) defaults to the robot's
    `control_latency`; `compute_delay` delays each action by the whole control periods its decision
    took (wall time of `controller.act`). Raises ConfigError when the episode length is unknown.
    """
    episode = Episode(
        env,
        controller,
        callbacks,
        seconds=seconds,
        observer=observer,
        observer_seed=observer_seed,
        latency=latency,
        compute_delay=compute_delay,
        estimator=estimator,
    )
    return episode.run()


class Episode:
    """One episode stepped a control step at a time: `start`, then `step` with each decision on `view`
    until `done`, then `record`. `run_episode` flies one; lockstep flights (mjlearn.sim.lockstep) step
    several side by side, their decisions made together. The arguments are run_episode's."""

    def __init__(
        self,
        env: control.Environment,
        controller: Controller,
        callbacks: Sequence[BaseCallback] = (),
        *,
        seconds: float | None = None,
        observer: Observer | None = None,
        observer_seed: int | None = None,
        latency: int | None = None,
        compute_delay: bool = False,
        estimator: Observer | None = None,
    ):
        """Raises ConfigError when the episode length is unknown."""
        self.env, self.controller, self.callbacks = env, controller, tuple(callbacks)
        self.physics, self.task = env.physics, env.task
        self.robot = getattr(self.task, "robot", None)
        self.observer, self.estimator, self._reads_state = _sensors(self.robot, observer, estimator)
        self.observer_seed, self.compute_delay = observer_seed, compute_delay
        self.sensed = sensed_keys(controller, self.robot)  # what the controller may read, once an episode
        self.control_dt = env.control_timestep()
        self.n_sub = int(round(self.control_dt / self.physics.timestep()))
        self.latency = robot_latency(env) if latency is None else latency
        if seconds is None:
            seconds = getattr(env, "time_limit", None)
            if seconds is None:
                raise ConfigError(
                    "run_episode needs `seconds` for an environment without a public time_limit"
                )
        limit = seconds / self.control_dt
        self.max_steps = int(round(limit)) if np.isfinite(limit) else np.iinfo(np.int64).max

    def _observe(self, obs, step: int) -> Mapping[str, np.ndarray]:
        """The observation before control step `step`, with the sensors' reading and pending actions."""
        obs = dict(obs)
        if self.observer is not None:
            obs["measured"] = self.observer(obs, self.physics.data.time)
            if self._reads_state:
                obs["estimate"] = obs["measured"]
        if self.estimator is not None:
            obs["estimate"] = self.estimator(obs, self.physics.data.time)
        obs["pending_actions"] = self.pipeline.pending(step)
        return obs

    def start(self) -> None:
        """Reset the task, the sensors and the controller; the callbacks see the first observation."""
        timestep = self.env.reset()
        self.pipeline = ActionPipeline(self.latency, self.physics.data.ctrl)  # until a decision lands: hover
        self.steps, self.total_reward, self.reason, self.message, self.late = 0, 0.0, "time_limit", "", 0
        if self.observer is not None:
            self.observer.reset(self.observer_seed)
        if self.estimator is not None:
            self.estimator.reset(estimator_seed(self.observer_seed))
        self.controller.reset()
        self.observation = self._observe(timestep.observation, 0)
        for cb in self.callbacks:
            cb.on_episode_start(self.env, self.observation)
        self.per_physics = [cb for cb in self.callbacks if getattr(cb, "wants_physics_steps", False)]
        self.done = self.steps >= self.max_steps

    def run(self) -> EpisodeRecord:
        """Fly the whole episode, its controller deciding each step (what `run_episode` does)."""
        self.start()
        while not self.done:
            started = time.perf_counter()
            action = self.controller.act(self.view())
            self.step(action, time.perf_counter() - started)
        return self.record()

    def view(self) -> Mapping[str, np.ndarray]:
        """What the controller may read of the current observation (`controller_view`)."""
        return controller_view(self.observation, self.sensed, self.robot)

    def step(self, action, decision_s: float = 0.0) -> None:
        """Apply the decision `action` (which took `decision_s` seconds of wall time) through the
        latency, step physics over one control step, call the callbacks; `done` once the episode ends."""
        delay = math.floor(decision_s / self.control_dt) if self.compute_delay else 0
        self.late += delay > 0
        applied = (
            self.pipeline.push(self.steps, action, delay) if self.latency or self.compute_delay else action
        )
        if not self._physics_step(applied):
            self.done = True
            return
        task, physics = self.task, self.physics
        task.after_step(physics)
        reward = task.get_reward(physics)
        next_observation = self._observe(task.get_observation(physics), self.steps + 1)
        self.total_reward += reward
        transition = Transition(
            self.observation,
            np.asarray(action, float),
            next_observation,
            reward,
            self.steps,
            np.asarray(applied, float),
        )
        for cb in self.callbacks:
            cb.after_control_step(transition)
        self.steps += 1
        self.observation = next_observation
        if task.get_termination(physics) is not None:
            self.reason = task.end_reason or "terminated"
            self.done = True
        self.done = self.done or self.steps >= self.max_steps

    def _physics_step(self, applied) -> bool:
        """The task's action and the control step's physics steps; False when the episode ended there
        (an invalid action, a physics divergence)."""
        try:
            self.task.before_step(applied, self.physics)
        except ActionError as error:
            if np.shape(applied) != (self.robot.nu,):
                raise
            self.reason, self.message = "invalid_action", str(error)
            return False
        try:
            if self.per_physics:
                for _ in range(self.n_sub):
                    self.physics.step()
                    for cb in self.per_physics:
                        cb.after_physics_step(self.physics)
            else:
                self.physics.step(self.n_sub)
        except control.PhysicsError as error:
            self.reason, self.message = "physics_divergence", str(error)
            return False
        return True

    def record(self) -> EpisodeRecord:
        """What happened; the callbacks see it (call once, when `done`)."""
        record = EpisodeRecord(
            steps=self.steps,
            seconds=self.steps * self.control_dt,
            end_reason=self.reason,
            clipped_actions=getattr(self.task, "clipped_actions", 0),
            total_reward=self.total_reward,
            message=self.message,
            late_actions=int(self.late),
        )
        for cb in self.callbacks:
            cb.on_episode_end(record)
        return record
