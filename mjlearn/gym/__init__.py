"""gymnasium face of the suite: every (robot, task) of `mjlearn.suite.ALL_TASKS` as registered ids.

`import mjlearn.gym` registers, for every shipped robot and task (realistic variants included:
`crazyflie_real` -> `mjlearn/CrazyflieRealHover-v0`):
- `mjlearn/<Robot><Task>-v0` (`mjlearn/CrazyflieHover-v0`, `mjlearn/IonocraftFlyOut-v0`, ...): the
  thrust-space interface for model-based users: float64 actions in newtons (a Box of the actuator
  ranges), float64 observations (an unbounded Box), the task's tolerance reward;
- `mjlearn/<Robot><Task>Norm-v0` (`mjlearn/CrazyflieHoverNorm-v0`, ...): the RL interface that RL
  libraries take as it is (`normalize_actions=True`): float32 actions in [-1, 1] mapped to thrusts
  around hover (`mjlearn.gym.spaces`), float32 observations in a Box bounded where physics bounds
  them, the dense reward (`reward_type="dense"`, minus the MPC objective's cost: `mjlearn.gym.rewards`).
  stable-baselines3's `check_env` passes on them without a warning.
The environment wraps the same dm_control task:

- observation: one flat vector, the task's observation entries in order: `state` (the 12-state x y z
  vx vy vz roll pitch yaw wx wy wz of eq. 10), `gyro` (3), `accelerometer` (3), `orientation`
  (framequat w x y z), 22 values, names in `env.unwrapped.observation_names`;
  `observation_keys=("state",)` keeps only those entries; the oracle's privileged entries (`physics`,
  `physics_params`: MuJoCo's full state and the episode's physics draw) only when named. On the
  ideal robots the entries are the simulator's truth; on the realistic variants (`*_real`) what the
  robot's sensors give (`mjlearn.gym.sensing`: noise, bias, IMU rate, attitude filter), the readings
  mjlearn's models are trained on, and each action first acts `control_latency` steps after it is
  decided (the hover thrust acts until then), as in mjlearn's episode loop;
- `terminated`: the task ended the episode (tilt, left the flight box, physics diverged; the reason in
  `info["end_reason"]`); `truncated`: the time limit (`info["end_reason"] == "time_limit"`);
- `reset(seed=s)` seeds the initial state exactly like `suite.load(robot, task, task_kwargs={"random": s})`
  (and a realistic robot's sensor streams from gymnasium's `np_random`); later resets without a seed
  continue those streams, as dm_control's do;
- `render_mode="rgb_array"`: frames from the MJCF camera `camera` (default `track`) through mjlearn's
  headless renderer (EGL, or OSMesa), `width` x `height` pixels; only then is a GL backend needed.

`mjlearn/LearnedModel-v0` and `mjlearn/LearnedModelNorm-v0` (`make(id, model="model.pt", task="hover")`,
`gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point", model=..., task=...)`) fly a
task on a fitted dynamics model instead of MuJoCo, with the task's start, reward and termination
(`mjlearn.gym.model_env`).

Requires the `gym` extra (`pip install "mjlearn[gym]"`, which scripts/setup.sh installs).
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # the optional extra
    raise ImportError(
        'mjlearn.gym needs gymnasium: pip install "mjlearn[gym]" (or pip install gymnasium)'
    ) from None

from mjlearn import suite
from mjlearn.errors import UnknownNameError
from mjlearn.gym.env import FlyerEnv
from mjlearn.gym.model_env import ModelEnv, ModelVectorEnv
from mjlearn.gym.rewards import REWARD_TYPES

NAMESPACE = "mjlearn"
VERSION = 0
NORMALIZED_SUFFIX = "Norm"  # mjlearn/CrazyflieHover-v0 -> mjlearn/CrazyflieHoverNorm-v0


def env_id(robot: str, task: str, normalized: bool = False) -> str:
    """The registered id of a suite task: crazyflie_real, fly-out -> mjlearn/CrazyflieRealFlyOut-v0
    (`normalized`: mjlearn/CrazyflieRealFlyOutNorm-v0)."""
    camel = "".join(part.capitalize() for word in (robot, task) for part in word.replace("-", "_").split("_"))
    return f"{NAMESPACE}/{camel}{NORMALIZED_SUFFIX if normalized else ''}-v{VERSION}"


ENV_IDS: dict[str, tuple[str, str]] = {env_id(robot, task): (robot, task) for robot, task in suite.ALL_TASKS}
NORMALIZED_IDS: dict[str, tuple[str, str]] = {
    env_id(robot, task, normalized=True): (robot, task) for robot, task in suite.ALL_TASKS
}

# A fitted model's task (mjlearn.gym.model_env): make(MODEL_ID, model="model.pt", task="hover")
MODEL_IDS: dict[str, dict] = {
    f"{NAMESPACE}/LearnedModel-v{VERSION}": {},
    f"{NAMESPACE}/LearnedModel{NORMALIZED_SUFFIX}-v{VERSION}": {"normalize_actions": True},
}


def register_envs() -> None:
    """Register every id of ENV_IDS, NORMALIZED_IDS and MODEL_IDS with gymnasium (idempotent)."""
    for name, extra in MODEL_IDS.items():
        if name not in gymnasium.registry:
            gymnasium.register(id=name, entry_point=ModelEnv, vector_entry_point=ModelVectorEnv, kwargs=extra)
    for ids, extra in ((ENV_IDS, {}), (NORMALIZED_IDS, {"normalize_actions": True})):
        for name, (robot, task) in ids.items():
            if name not in gymnasium.registry:
                gymnasium.register(
                    id=name, entry_point=FlyerEnv, kwargs={"robot": robot, "task": task, **extra}
                )


def make(name: str, **kwargs) -> gymnasium.Env:
    """`gymnasium.make(name, **kwargs)` for a mjlearn id; an unknown id lists the registered ones.

    Raises UnknownNameError for an id that is not one of ENV_IDS, NORMALIZED_IDS or MODEL_IDS.
    """
    if name not in ENV_IDS and name not in NORMALIZED_IDS and name not in MODEL_IDS:
        raise UnknownNameError("gym id", name, [*ENV_IDS, *NORMALIZED_IDS, *MODEL_IDS])
    register_envs()
    return gymnasium.make(name, **kwargs)


register_envs()

__all__ = [
    "ENV_IDS",
    "MODEL_IDS",
    "NORMALIZED_IDS",
    "REWARD_TYPES",
    "FlyerEnv",
    "ModelEnv",
    "ModelVectorEnv",
    "env_id",
    "make",
    "register_envs",
]
