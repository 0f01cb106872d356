"""`FlyerEnv`: a mjlearn suite task behind the gymnasium API (the ids and options: `mjlearn.gym`)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import gymnasium
import numpy as np
from dm_control.rl import control

from mjlearn import suite
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.gym.rewards import REWARD_TYPES, DenseReward
from mjlearn.gym.sensing import Sensors
from mjlearn.gym.spaces import ThrustScale, interface_spaces, observation_bounds, rl_observation
from mjlearn.robots import load_robot
from mjlearn.sim.loop import ActionPipeline
from mjlearn.suite.flyer import check_action

ENTRY_NAMES = {
    "state": ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz"),
    "gyro": ("gx", "gy", "gz"),
    "accelerometer": ("ax", "ay", "az"),
    "orientation": ("qw", "qx", "qy", "qz"),
}


def acting_action(action, ended: bool, scale, pipeline, step: int, size: int) -> np.ndarray:
    """The (size,) thrusts that act at control step `step` for the decided `action` of an env: mapped from
    [-1, 1] by `scale` (normalised ids), delayed by `pipeline` (the latency; None: none), not yet clipped.
    Shared by the MuJoCo and the learned-model envs.

    Raises gymnasium's ResetNeeded when no episode runs (`ended`), ActionError for an action of the
    wrong shape or not finite.
    """
    if ended:
        raise gymnasium.error.ResetNeeded(
            "no episode is running (none was reset yet, or it terminated or was truncated): call reset() "
            "before stepping"
        )
    thrust = check_action(action, size)
    thrust = scale.thrust(thrust) if scale is not None else thrust
    return pipeline.push(step, thrust) if pipeline is not None else thrust


class FlyerEnv(gymnasium.Env):
    """A mjlearn suite task (`suite.load(robot, task)`) behind the gymnasium API (see `mjlearn.gym`)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        robot: str = "crazyflie",
        task: str = "hover",
        render_mode: str | None = None,
        observation_keys: Sequence[str] | None = None,
        time_limit: float | None = None,
        camera: str = "track",
        width: int = 320,
        height: int = 240,
        normalize_actions: bool = False,
        reward_type: str | None = None,
    ):
        """`robot`: name or MJCF path; `time_limit`: episode seconds (default: the robot's episode);
        `normalize_actions`: the RL interface (float32 [-1, 1] actions around hover, float32 bounded
        observations); `reward_type`: "tolerance", "dense" or "survival" (`mjlearn.gym.rewards`;
        default: dense when normalised).

        Raises UnknownNameError for an unknown robot, task, observation entry, render mode or reward
        type; ConfigError for a time limit that is not a finite number of seconds of at least one control
        step, no observation entry, a robot whose hover thrust leaves no band to normalise into, or the
        survival reward of a task without a crash cost (fly-out);
        EnvironmentIOError (RenderBackendError) when rendering is asked for and no GL backend works.
        """
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UnknownNameError("render mode", str(render_mode), self.metadata["render_modes"])
        reward_type = ("dense" if normalize_actions else "tolerance") if reward_type is None else reward_type
        if reward_type not in REWARD_TYPES:
            raise UnknownNameError("reward type", str(reward_type), REWARD_TYPES)
        limit = _time_limit(time_limit, load_robot(robot).control_dt)
        self._env = suite.load(robot, task, environment_kwargs=limit)
        self.robot = self._env.task.robot
        spec = self._env.observation_spec()
        self._keys = _observation_keys(observation_keys, spec)
        sizes = {key: int(np.prod(spec[key].shape)) for key in self._keys}
        self.observation_names = tuple(
            name for key in self._keys for name in ENTRY_NAMES.get(key, _numbered(key, sizes[key]))
        )
        self.normalized = bool(normalize_actions)
        self.reward_type = reward_type
        self._scale = ThrustScale.for_robot(self.robot) if self.normalized else None
        self._bounds = observation_bounds(self._keys, sizes, self.robot, self._env.task.target)
        self.observation_space, self.action_space = interface_spaces(
            self.normalized, self._bounds, self.robot
        )
        self._sensors = None if self.robot.is_ideal else Sensors(self.robot, self._keys)
        self._dense = (
            DenseReward(self.robot, task, self._env.task.target, survival=reward_type == "survival")
            if reward_type != "tolerance"
            else None
        )
        self._max_steps = round(self._env.time_limit / self._env.control_timestep())
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._env.control_timestep())}
        self._camera, self._size = camera, (width, height)
        self._renderer = None
        self._ended = True  # no episode running (none yet, or it ended): step needs a reset first
        self._pipeline, self._steps = None, 0  # set by reset()
        if render_mode is not None:
            from mjlearn.sim.gl import require_backend
            from mjlearn.sim.render import camera_id

            require_backend()  # a missing or bad GL backend fails now, not at render()
            camera_id(self._env.physics.model.ptr, camera)  # an unknown camera too

    @property
    def dm_env(self) -> suite.Environment:
        """The dm_control environment underneath."""
        return self._env

    def true_state(self) -> np.ndarray:
        """The simulator's 12-state now (what no realistic robot's observation holds: for evaluation)."""
        return self._env.physics.state()

    def _observe(self, observation) -> np.ndarray:
        """The flat observation: the sensors' readings (realistic robots) or the truth (ideal ones)."""
        if self._sensors is not None:
            observation = self._sensors(observation, float(self._env.physics.data.time))
        flat = np.concatenate([np.asarray(observation[k], np.float64).ravel() for k in self._keys])
        return rl_observation(flat, self._bounds) if self.normalized else flat

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.task.seed(seed)  # the task's RandomState, exactly as task_kwargs={"random": seed}
        timestep = self._env.reset()
        if self._sensors is not None:
            self._sensors.reset(self.np_random)
        latency = self.robot.control_latency
        self._pipeline = ActionPipeline(latency, self._env.physics.data.ctrl) if latency else None
        self._steps, self._ended = 0, False
        self._last_state = self.true_state()
        self._last_observation = self._observe(timestep.observation)
        return self._last_observation, self._info()

    def step(self, action):
        """Raises gymnasium's ResetNeeded before the first reset or after the episode ended (dm_control
        would silently start a new one, with no reward), ActionError for an action of the wrong shape or
        not finite."""
        applied = acting_action(action, self._ended, self._scale, self._pipeline, self._steps, self.robot.nu)
        self._steps += 1
        try:
            timestep = self._env.step(applied)
        except control.PhysicsError as error:
            return self._diverged(applied, str(error))
        terminated = timestep.last() and timestep.discount == 0.0
        truncated = timestep.last() and not terminated
        self._ended = bool(timestep.last())
        info = self._info()
        if terminated:
            info["end_reason"] = self._env.task.end_reason
        elif truncated:
            info["end_reason"] = "time_limit"
        self._last_state = self.true_state()
        self._last_observation = self._observe(timestep.observation)
        reward = self._reward(float(timestep.reward), applied, bool(terminated))
        return self._last_observation, reward, bool(terminated), bool(truncated), info

    def _diverged(self, applied: np.ndarray, message: str):
        """The step whose physics diverged: terminated, with the last observation of a real state."""
        self._ended = True
        info = {**self._info(), "end_reason": "physics_divergence", "message": message}
        reward = 0.0 if self._dense is None else self._reward(0.0, applied, True)
        return self._last_observation, reward, True, False, info

    def _reward(self, tolerance: float, applied: np.ndarray, terminated: bool) -> float:
        if self._dense is None:
            return tolerance
        reference = getattr(self._env.task, "reference", None)  # a tracking task's
        self._dense.follow(reference, float(self._env.physics.data.time), self._last_state)
        return self._dense.step(
            self._last_state, self.robot.clip(applied), self._max_steps - self._steps, terminated
        )

    def _info(self) -> dict:
        return {"time": float(self._env.physics.data.time), "clipped_actions": self._env.task.clipped_actions}

    def render(self):
        if self.render_mode is None:
            return None
        from mjlearn.sim.render import camera_id, make_renderer

        physics = self._env.physics
        if self._renderer is None:
            self._renderer = make_renderer(physics.model.ptr, *self._size)
        self._renderer.update_scene(physics.data.ptr, camera=camera_id(physics.model.ptr, self._camera))
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _time_limit(value: float | None, control_dt: float) -> dict:
    """The environment kwargs of a time limit (none: the robot's episode), checked."""
    if value is None:
        return {}
    number = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and value >= control_dt):
        raise ConfigError(
            f"time_limit must be a finite number of seconds of at least one control step "
            f"({control_dt:g} s), got {value!r}"
        )
    return {"time_limit": float(value)}


def _observation_keys(requested: Sequence[str] | str | None, spec) -> tuple[str, ...]:
    """The entries to observe: the request checked against the task's `spec` (None: all but the
    privileged; one name alone counts as a one-entry request)."""
    if requested is None:
        return tuple(k for k in spec if k not in suite.PRIVILEGED_OBSERVATIONS)
    keys = (requested,) if isinstance(requested, str) else tuple(requested)
    if not keys:
        raise ConfigError(
            f"observation_keys is empty: name at least one of {', '.join(spec)} (None: all but the "
            f"privileged {', '.join(suite.PRIVILEGED_OBSERVATIONS)})"
        )
    for key in keys:
        if key not in spec:
            raise UnknownNameError("observation entry", str(key), spec)
    if len(set(keys)) != len(keys):
        raise ConfigError(f"observation_keys must not repeat an entry, got {keys}")
    return keys


def _numbered(key: str, size: int) -> tuple[str, ...]:
    return tuple(f"{key}_{i}" for i in range(size))


__all__ = ["ENTRY_NAMES", "FlyerEnv"]
