"""The flying-robot domain: one Physics for every robot in models_xml/, and its tasks.

After dm_control's suite/cartpole.py: a `Physics` subclass with small named getters, `Task`s with
initialize_episode / get_observation / get_reward / get_termination, and a registry of tasks.
"""

from __future__ import annotations

import collections
from collections.abc import Callable

import mujoco as mj
import numpy as np
from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from mjlearn.errors import ActionError, ConfigError
from mjlearn.robots import Robot
from mjlearn.robots import state as state_lib
from mjlearn.robots.variation import NOMINAL, PhysicsDraw, Variation, draw_physics, randomises
from mjlearn.suite.disturbances import DisturbanceConfig, Disturbances
from mjlearn.suite.references import DEFAULT_REFERENCE, Reference, make_reference

TASKS: dict[str, Callable[..., base.Task]] = {}
TERMINATIONS = ("physics_divergence", "tilt", "left_box")  # end reasons, in order of precedence
FULL_STATE = mj.mjtState.mjSTATE_FULLPHYSICS  # what the "physics" observation holds (mj_getState)
PRIVILEGED_OBSERVATIONS = ("physics", "physics_params")  # the simulator's truth for the oracle: no sensor
REFERENCE_POINTS = 30  # H: a tracking task observes its reference now and at the next H control steps


def register_task(name: str):
    """Class decorator adding a task to TASKS under `name`."""

    def wrap(cls):
        TASKS[name] = cls
        return cls

    return wrap


START_BOUND_FRACTION = 0.8  # a start's position offset lies within this fraction of the hover bound
START_DRAWS = 100  # redraws before an offset is pulled onto that sphere (a noise far wider than the bound)


def start_offset(rng: np.random.RandomState, noise: float, hover_bound: float) -> np.ndarray:
    """A normal position offset of std `noise`, redrawn until it lies within START_BOUND_FRACTION of the
    hover bound. Why: a hover succeeds only if the robot never strays beyond the bound, so a start drawn
    outside it (about 3 % of the Crazyflie's, whose 5 cm std meets a 15 cm bound) failed before any
    controller acted. A draw already inside is kept, so most seeds start exactly as before."""
    limit = START_BOUND_FRACTION * hover_bound
    for _ in range(START_DRAWS):
        offset = rng.normal(0.0, noise, 3)
        distance = float(np.linalg.norm(offset))
        if distance <= limit:
            return offset
    return offset * (limit / distance)


class Physics(mujoco.Physics):
    """Physics with named getters for a robot's free body and IMU."""

    def qpos_qvel(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[0:7], self.data.qvel[0:6]

    def state(self) -> np.ndarray:
        """The 12-state of eq. (10), computed once per physics state (observation, reward and
        termination all ask for it after every step)."""
        qpos, qvel = self.data.qpos[0:7], self.data.qvel[0:6]
        key = qpos.tobytes() + qvel.tobytes()
        if key != getattr(self, "_state_key", None):
            self._state = state_lib.state_from_qpos_qvel(qpos, qvel)
            self._state_key = key
        return self._state.copy()

    def set_state12(self, state: np.ndarray) -> None:
        qpos, qvel = state_lib.qpos_qvel_from_state(state)
        self.data.qpos[0:7], self.data.qvel[0:6] = qpos, qvel

    def full_state(self) -> np.ndarray:
        """MuJoCo's full physics state (time, qpos, qvel, actuator activations, ...; mj_getState)."""
        model, data = self.model.ptr, self.data.ptr
        state = np.empty(mj.mj_stateSize(model, FULL_STATE))
        mj.mj_getState(model, data, state, FULL_STATE)
        return state

    def position(self) -> np.ndarray:
        return self.data.qpos[0:3].copy()

    def gyro(self) -> np.ndarray:
        return self.named.data.sensordata["gyro"].copy()

    def accelerometer(self) -> np.ndarray:
        return self.named.data.sensordata["accelerometer"].copy()

    def orientation(self) -> np.ndarray:
        return self.named.data.sensordata["orientation"].copy()


class FlyerTask(base.Task):
    """Shared mechanics of every flying task: start near hover, observe, end on tip-over or escape."""

    def __init__(
        self,
        robot: Robot,
        target: np.ndarray | None = None,
        perturb: bool = True,
        random=None,
        physics: PhysicsDraw | None = None,
    ):
        """`target`: world position to hold (default: above the origin at the robot's hover height).
        `physics`: the airframe every episode flies (one robot flown repeatedly); None: each episode
        of a randomising robot draws its own from its seed."""
        super().__init__(random=random)
        self.robot = robot
        height = robot.param("hover_height")
        self.target = np.array([0.0, 0.0, height]) if target is None else np.asarray(target, float)
        self.perturb = perturb
        self.end_reason: str | None = None
        self.clipped_actions = 0
        self.variation = Variation(robot) if randomises(robot) else None
        self.physics_draw: PhysicsDraw = NOMINAL  # this episode's physics, relative to the robot file
        self.airframe = physics  # the draw every episode flies, or None

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        return specs.BoundedArray(
            shape=(self.robot.nu,),
            dtype=np.float64,
            minimum=self.robot.ctrl_low,
            maximum=self.robot.ctrl_high,
            name="thrust",
        )

    def seed(self, seed: int) -> None:
        """Re-seed the initial-state draws (the task's RandomState, in place: a new one costs 100x more),
        so that each episode of a collection has its own seed."""
        self.random.seed(seed)

    def initial_state(self) -> np.ndarray:
        """The target with a random perturbation drawn from the task's seed (the episode's x_0)."""
        robot, rng = self.robot, self.random
        x0 = np.zeros(12)
        x0[state_lib.POSITION] = self.target
        if self.perturb:
            x0[0:3] += start_offset(rng, robot.param("init_position_noise"), robot.param("hover_bound"))
            x0[3:6] = rng.normal(0.0, robot.param("init_velocity_noise"), 3)
            x0[6:9] = rng.normal(0.0, robot.param("init_angle_noise"), 3)
            x0[9:12] = rng.normal(0.0, robot.param("init_rate_noise"), 3)
        return x0

    def draw_physics(self) -> PhysicsDraw:
        """The episode's mass, inertia and motor factors: the task's airframe when it has one, else
        drawn from the task's seed after x_0 (nothing is drawn for a robot without randomisation ranges)."""
        if self.airframe is not None:
            return self.airframe
        return draw_physics(self.robot, self.random)

    def place(self, physics: Physics, x0: np.ndarray) -> None:
        """Put the robot at 12-state `x0`, thrusts at hover (inside `physics.reset_context()`); lagging
        motors start at steady state (activation = hover thrust)."""
        physics.set_state12(x0)
        physics.data.ctrl[:] = self.robot.hover_thrust
        set_hover_activation(physics.model.ptr, physics.data.ptr, self.robot)

    def initialize_episode(self, physics: Physics) -> None:
        """Start at `initial_state()`, with this episode's physics (`draw_physics`) in the model."""
        x0 = self.initial_state()
        self.physics_draw = self.draw_physics()
        if self.variation is not None:
            self.variation.apply(physics.model.ptr, self.physics_draw)
        self.place(physics, x0)
        self.end_reason = None
        self.clipped_actions = 0
        super().initialize_episode(physics)

    def before_step(self, action, physics: Physics) -> None:
        """Refuse malformed actions before MuJoCo sees them; clip out-of-range ones and count them."""
        action = check_action(action, self.robot.nu)
        clipped = self.robot.clip(action)
        if np.any(clipped != action):
            self.clipped_actions += 1
        physics.set_control(clipped)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """The 12-state (ground truth), the raw IMU sensors, and for the oracle alone the true MuJoCo
        state (`physics`, activations included) and the episode's physics factors (`physics_params`,
        `PhysicsDraw.vector`)."""
        obs = collections.OrderedDict()
        obs["state"] = physics.state()
        obs["gyro"] = physics.gyro()
        obs["accelerometer"] = physics.accelerometer()
        obs["orientation"] = physics.orientation()
        obs["physics"] = physics.full_state()
        obs["physics_params"] = self.physics_draw.vector()
        return obs

    def get_termination(self, physics: Physics) -> float | None:
        """Discount 0 when the robot tips over, leaves its flight box, or the physics diverges."""
        code = int(termination_codes(physics.state(), self.robot, self.target))
        if code == 0:
            return None
        self.end_reason = TERMINATIONS[code - 1]
        return 0.0

    def metric_inputs(self, states: int) -> dict:
        """What `evaluation.flight_metrics` needs of this episode beyond the flight, for `states` states
        (one per control step from the start): nothing for a hover."""
        return {}

    def _upright(self, physics: Physics) -> float:
        tilt = state_lib.tilt(physics.state()[6:9])
        return float(rewards.tolerance(tilt, bounds=(0.0, 0.05), margin=self.robot.param("tilt_limit")))


@register_task("hover")
class Hover(FlyerTask):
    """Hold the target position, level: reward 1 within a robot length of it, decaying outside."""

    def get_reward(self, physics: Physics) -> float:
        scale = self.robot.param("length_scale")
        distance = np.linalg.norm(physics.position() - self.target)
        near = rewards.tolerance(distance, bounds=(0.0, scale), margin=10 * scale, sigmoid="gaussian")
        return float(near) * self._upright(physics)


@register_task("fly-out")
class FlyOut(FlyerTask):
    """Fly outward in x-y at the hover height: reward grows with horizontal distance, level and at height."""

    def get_reward(self, physics: Physics) -> float:
        scale = self.robot.param("length_scale")
        x = physics.position()
        box = np.asarray(self.robot.params["flight_box"])
        outward = min(np.linalg.norm(x[0:2] - self.target[0:2]) / np.linalg.norm(box[0:2]), 1.0)
        height = rewards.tolerance(x[2] - self.target[2], bounds=(-scale, scale), margin=10 * scale)
        return float(outward * height) * self._upright(physics)


@register_task("track")
class Track(Hover):
    """Follow a named reference (mjlearn.suite.references) around the hover target, starting at its
    start point: reward 1 within a robot length of the reference's current point, decaying outside.

    The observation gains `reference`, the (H + 1, 3) world positions the reference holds now and at
    the next H control steps (a command, which any controller may read), and `reference_offset`, the
    same minus the robot's true position (the relative view, ground truth as `state` is). Robots
    without yaw authority track position alone (no task holds yaw).
    """

    def __init__(
        self,
        robot: Robot,
        reference: str = DEFAULT_REFERENCE,
        size: float | None = None,
        period: float | None = None,
        points: int = REFERENCE_POINTS,
        **kwargs,
    ):
        """Raises ConfigError for a reference that leaves the flight box (see `make_reference`)."""
        super().__init__(robot, **kwargs)
        self.reference: Reference = make_reference(reference, robot, size, period, center=self.target)
        self.points = int(points)

    def initial_state(self) -> np.ndarray:
        """The hover task's draw around the reference's start point."""
        x0 = super().initial_state()
        x0[state_lib.POSITION] += self.reference.position(0.0) - self.target
        return x0

    def horizon_points(self, time: float) -> np.ndarray:
        """(H + 1, 3) the reference now (`time`, s into the episode) and at the next H control steps."""
        return self.reference.points(time, self.points + 1, self.robot.control_dt)

    def metric_inputs(self, states: int) -> dict:
        """The reference at each of the flight's `states` control steps (what tracking is measured from)."""
        return {"reference": self.reference.position(self.robot.control_dt * np.arange(states))}

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = super().get_observation(physics)
        obs["reference"] = self.horizon_points(physics.data.time)
        obs["reference_offset"] = obs["reference"] - physics.position()
        return obs

    def get_reward(self, physics: Physics) -> float:
        scale = self.robot.param("length_scale")
        distance = np.linalg.norm(physics.position() - self.reference.position(physics.data.time))
        near = rewards.tolerance(distance, bounds=(0.0, scale), margin=10 * scale, sigmoid="gaussian")
        return float(near) * self._upright(physics)


@register_task("disturb")
class Disturb(Hover):
    """Hover under wind with gusts, a push at a random time and a payload added mid-flight
    (mjlearn.suite.disturbances); the reward is the hover task's. Options: `wind` (mean speed along
    +x, m/s), `gust` (the gusts' std per axis, m/s), `push` (the push's velocity change, m/s) and, in
    `disturbance`, any DisturbanceConfig field."""

    def __init__(
        self,
        robot: Robot,
        wind: float | None = None,
        gust: float | None = None,
        push: float | None = None,
        disturbance: dict | None = None,
        **kwargs,
    ):
        """Raises ConfigError for an option given twice (`gust` or `push` and its field in
        `disturbance`) and for an unknown or invalid DisturbanceConfig field."""
        super().__init__(robot, **kwargs)
        options = dict(disturbance or {})
        for name, field, value in (("gust", "gust_std", gust), ("push", "push_speed", push)):
            if value is not None and field in options:
                raise ConfigError(f"disturb's {name} and disturbance {field} say the same: give one")
            if value is not None:
                options[field] = float(value)
        self.disturbances = Disturbances(DisturbanceConfig.for_robot(robot, wind, **options), robot)
        self.applied_force = np.zeros(3)  # N, world: the last control step's disturbance force

    def initialize_episode(self, physics: Physics) -> None:
        """The hover start, then this episode's push drawn from the task's seed (after x0 and physics)."""
        self.disturbances.restore(physics.model.ptr)  # the payload off before the physics draw
        super().initialize_episode(physics)
        model = physics.model.ptr
        body = model.body(self.robot.body).id
        bodies = np.flatnonzero(model.body_rootid == body)
        self.disturbances.start(self.random, model, body, bodies)
        physics.data.xfrc_applied[:] = 0.0
        self.applied_force = np.zeros(3)

    def metric_inputs(self, states: int) -> dict:
        """When this episode's push landed (what the recovery is timed from)."""
        return {"push_s": self.disturbances.push_time}

    def before_step(self, action, physics: Physics) -> None:
        super().before_step(action, physics)
        dt = self.robot.control_dt
        self.applied_force = self.disturbances.apply(
            self.random, physics.model.ptr, physics.data.ptr, float(physics.data.time), dt
        )


def check_action(action, size: int) -> np.ndarray:
    """`action` as a (size,) float array (one thrust per actuator); raises ActionError for another
    shape or a value not finite."""
    action = np.asarray(action, dtype=float)
    if action.shape != (size,):
        raise ActionError(f"action must have shape ({size},) (one thrust per actuator), got {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ActionError(f"action must be finite, got {action.tolist()}")
    return action


def termination_codes(states: np.ndarray, robot: Robot, target: np.ndarray) -> np.ndarray:
    """Per (..., 12) state: 0 while flying, else 1 + the index in TERMINATIONS of the first that applies.

    Vectorised, so that the fast path ends its episodes exactly where the loop's task would.
    """
    states = np.asarray(states, dtype=float)
    box = np.asarray(robot.params["flight_box"])
    finite = np.all(np.isfinite(states), axis=-1)
    tilted = state_lib.tilt(states[..., 6:9]) > robot.param("tilt_limit")
    # the floor bounds the box too: within a robot length of it the robot has touched down (resting on
    # its contacts, z never reaches 0, and an episode sitting on the floor is not a flight)
    landed = states[..., 2] <= robot.param("length_scale")
    outside = np.any(np.abs(states[..., 0:3] - target) > box, axis=-1) | landed
    return np.where(~finite, 1, np.where(tilted, 2, np.where(outside, 3, 0)))


def set_hover_activation(model, data, robot: Robot) -> None:
    """Activations of lagging thrust actuators at the hover thrust: the motors at steady state."""
    for i, name in enumerate(robot.actuators):
        address = model.actuator(name).actadr[0]
        if address >= 0:
            data.act[address] = robot.hover_thrust[i]


class Environment(control.Environment):
    """dm_control's Environment, with its episode length public (`time_limit`, seconds)."""

    def __init__(self, physics: Physics, task: base.Task, time_limit: float = float("inf"), **kwargs):
        super().__init__(physics, task, time_limit=time_limit, **kwargs)
        self.time_limit = float(time_limit)


def make_environment(
    robot: Robot, task: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None
) -> Environment:
    """An Environment flying `robot` on `task`, control step from the robot's MJCF."""
    physics = Physics.from_model(wrapper.MjModel(robot.model()))  # the completed MJCF (robots.complete)
    task_obj = TASKS[task](robot, **(task_kwargs or {}))
    kwargs = {"time_limit": robot.param("episode_seconds"), "control_timestep": robot.control_dt}
    kwargs.update(environment_kwargs or {})
    return Environment(physics, task_obj, **kwargs)
