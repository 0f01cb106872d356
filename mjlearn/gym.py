"""gymnasium face of the suite: every (robot, task) of `mjlearn.suite.ALL_TASKS` as a registered id.

`import mjlearn.gym` registers `mjlearn/<Robot><Task>-v0` for every shipped robot and task
(`mjlearn/CrazyflieHover-v0`, `mjlearn/IonocraftFlyOut-v0`, ..., realistic variants included:
`crazyflie_real` -> `mjlearn/CrazyflieRealHover-v0`); with mjlearn installed, gymnasium also finds
them through its `gymnasium.envs` plugin entry point. The environment wraps the same dm_control task:

- observation: one flat float64 vector, the task's observation entries in order: `state` (the
  12-state x y z vx vy vz roll pitch yaw wx wy wz of eq. 10), `gyro` (3), `accelerometer` (3),
  `orientation` (framequat w x y z), 22 values, names in `env.unwrapped.observation_names`;
  `observation_keys=("state",)` keeps only those entries; the oracle's privileged entries (`physics`,
  `physics_params`: MuJoCo's full state and the episode's physics draw) only when named. A Box from the dm_env specs (unbounded);
- action: the four actuator commands, a Box from the dm_env action spec (the actuator ranges);
- `terminated`: the task ended the episode (tilt, left the flight box, physics diverged; the reason in
  `info["end_reason"]`); `truncated`: the time limit (`info["end_reason"] == "time_limit"`);
- `reset(seed=s)` seeds the initial state exactly like `suite.load(robot, task, task_kwargs={"random": s})`;
  later resets without a seed continue that stream, as dm_control's do;
- `render_mode="rgb_array"`: frames from the MJCF camera `camera` (default `track`) through mjlearn's
  headless renderer (EGL, or OSMesa), `width` x `height` pixels.

Requires the `gym` extra (`pip install "mjlearn[gym]"`, which scripts/setup.sh installs).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from dm_control.rl import control

from mjlearn import suite
from mjlearn.errors import UnknownNameError

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # the optional extra
    raise ImportError(
        'mjlearn.gym needs gymnasium: pip install "mjlearn[gym]" (or pip install gymnasium)'
    ) from None

NAMESPACE = "mjlearn"
VERSION = 0
_ENTRY_NAMES = {
    "state": ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz"),
    "gyro": ("gx", "gy", "gz"),
    "accelerometer": ("ax", "ay", "az"),
    "orientation": ("qw", "qx", "qy", "qz"),
}


def env_id(robot: str, task: str) -> str:
    """The registered id of a suite task: crazyflie_real, fly-out -> mjlearn/CrazyflieRealFlyOut-v0."""
    camel = "".join(part.capitalize() for word in (robot, task) for part in word.replace("-", "_").split("_"))
    return f"{NAMESPACE}/{camel}-v{VERSION}"


ENV_IDS: dict[str, tuple[str, str]] = {env_id(robot, task): (robot, task) for robot, task in suite.ALL_TASKS}


class FlyerEnv(gymnasium.Env):
    """A mjlearn suite task (`suite.load(robot, task)`) behind the gymnasium API (see the module)."""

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
    ):
        """`robot`: name or MJCF path; `time_limit`: episode seconds (default: the robot's episode).

        Raises UnknownNameError for an unknown robot, task, observation entry or render mode.
        """
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UnknownNameError("render mode", str(render_mode), self.metadata["render_modes"])
        environment_kwargs = {} if time_limit is None else {"time_limit": time_limit}
        self._env = suite.load(robot, task, environment_kwargs=environment_kwargs)
        spec = self._env.observation_spec()
        default = tuple(k for k in spec if k not in suite.PRIVILEGED_OBSERVATIONS)
        keys = default if observation_keys is None else tuple(observation_keys)
        for key in keys:
            if key not in spec:
                raise UnknownNameError("observation entry", key, spec)
        self._keys = keys
        self.observation_names = tuple(
            name for key in keys for name in _ENTRY_NAMES.get(key, _numbered(key, spec[key].shape))
        )
        size = sum(int(np.prod(spec[key].shape)) for key in keys)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        action = self._env.action_spec()
        self.action_space = spaces.Box(
            low=np.asarray(action.minimum, np.float64),
            high=np.asarray(action.maximum, np.float64),
            dtype=np.float64,
        )
        self.robot = self._env.task.robot
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._env.control_timestep())}
        self._camera, self._size = camera, (width, height)
        self._renderer = None
        self._ended = True  # no episode running (none yet, or it ended): step needs a reset first
        if render_mode is not None:
            from mjlearn.render import camera_id

            camera_id(self._env.physics.model.ptr, camera)  # an unknown camera fails now, not at render()

    @property
    def dm_env(self) -> suite.Environment:
        """The dm_control environment underneath."""
        return self._env

    def _flat(self, observation) -> np.ndarray:
        return np.concatenate([np.asarray(observation[k], np.float64).ravel() for k in self._keys])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.task.seed(seed)  # the task's RandomState, exactly as task_kwargs={"random": seed}
        timestep = self._env.reset()
        self._ended = False
        return self._flat(timestep.observation), self._info()

    def step(self, action):
        """Raises gymnasium's ResetNeeded before the first reset or after the episode ended (dm_control
        would silently start a new one, with no reward), ActionError for an action of the wrong shape or
        not finite."""
        if self._ended:
            raise gymnasium.error.ResetNeeded(
                "no episode is running (none was reset yet, or it terminated or was truncated): call reset() "
                "before stepping"
            )
        action = np.asarray(action, dtype=np.float64)
        try:
            timestep = self._env.step(action)
        except control.PhysicsError as error:
            self._ended = True
            observation = self._flat(self._env.task.get_observation(self._env.physics))
            info = {**self._info(), "end_reason": "physics_divergence", "message": str(error)}
            return observation, 0.0, True, False, info
        terminated = timestep.last() and timestep.discount == 0.0
        truncated = timestep.last() and not terminated
        self._ended = bool(timestep.last())
        info = self._info()
        if terminated:
            info["end_reason"] = self._env.task.end_reason
        elif truncated:
            info["end_reason"] = "time_limit"
        return (
            self._flat(timestep.observation),
            float(timestep.reward),
            bool(terminated),
            bool(truncated),
            info,
        )

    def _info(self) -> dict:
        return {"time": float(self._env.physics.data.time), "clipped_actions": self._env.task.clipped_actions}

    def render(self):
        if self.render_mode is None:
            return None
        from mjlearn.render import camera_id, make_renderer

        physics = self._env.physics
        if self._renderer is None:
            self._renderer = make_renderer(physics.model.ptr, *self._size)
        self._renderer.update_scene(physics.data.ptr, camera=camera_id(physics.model.ptr, self._camera))
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _numbered(key: str, shape: tuple[int, ...]) -> tuple[str, ...]:
    return tuple(f"{key}_{i}" for i in range(int(np.prod(shape))))


def register_envs() -> None:
    """Register every id of ENV_IDS with gymnasium (idempotent; gymnasium's plugin entry point)."""
    for name, (robot, task) in ENV_IDS.items():
        if name not in gymnasium.registry:
            gymnasium.register(id=name, entry_point=FlyerEnv, kwargs={"robot": robot, "task": task})


def make(name: str, **kwargs) -> gymnasium.Env:
    """`gymnasium.make(name, **kwargs)` for a mjlearn id; an unknown id lists the registered ones.

    Raises UnknownNameError for an id that is not one of ENV_IDS.
    """
    if name not in ENV_IDS:
        raise UnknownNameError("gym id", name, ENV_IDS)
    register_envs()
    return gymnasium.make(name, **kwargs)


register_envs()

__all__ = ["ENV_IDS", "FlyerEnv", "env_id", "make", "register_envs"]
