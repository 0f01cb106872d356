"""A fitted dynamics model (`mjlearn train`'s model.pt) as a gymnasium environment, as MBPO steps one.

`ModelEnv(model, task)` flies the task on the model instead of MuJoCo: each step's next state is the
model's `predict` of the state and the thrusts that act in it; everything else is the task's own code,
so that an agent trained here optimises what it would on the MuJoCo id:
- start: the task's random start (`FlyerTask.initial_state`, seeded by `reset(seed=s)` as the MuJoCo
  ids seed it, draws consumed in the same order), so both ids start each seed's episodes alike;
- reward: the task's tolerance reward (the task's own `get_reward` on the predicted state) or the dense
  reward (`mjlearn.gym.rewards.DenseReward`, minus the MPC objective's cost, a crash paying the rest of
  the episode), as `reward_type` picks (default: dense when normalised);
- termination: `suite.flyer.termination_codes` (tilt, left the flight box, a non-finite prediction as
  `physics_divergence`) with its reason in `info["end_reason"]`; truncation at the time limit;
- spaces: those of the MuJoCo id observing `observation_keys=("state",)`: the 12-state (the model's
  variables, which must be the `full` observation set), thrusts in newtons, or the normalised interface
  (`normalize_actions=True`, `mjlearn.gym.spaces`: float32 actions in [-1, 1] around hover, float32
  observations clipped into the flight box's bounds).
An ensemble flies one member per episode, drawn from the env's `np_random` (MBPO's rollouts; TS-inf),
named in `info["member"]`. A model fitted with `action_delay=L` is fed the action decided L steps
earlier (the hover thrust until then), as it was fitted. On a realistic robot the model's state is the
sensors' reading it was trained on, so that is what the agent observes. Models with a history window
(`history > 0`) or trained on PWM commands are refused.

`start_from(state)` (after a reset) restarts the episode from a given 12-state at time 0, as MBPO
branches its model rollouts from real states (`mjlearn.policies.sb3_baselines.branch`).

`ModelVectorEnv(model, num_envs, task)` is the batched variant (`gymnasium.vector.VectorEnv`): all
rows step in one `predict` call; row i behaves as a `ModelEnv` reset with seed + i.
"""

from __future__ import annotations

import os

import gymnasium
import numpy as np
import torch

from mjlearn import suite
from mjlearn.data.meta import NEWTONS
from mjlearn.errors import ConfigError, ModelFileError, UnknownNameError
from mjlearn.gym.env import _time_limit, acting_action
from mjlearn.gym.rewards import REWARD_TYPES, DenseReward
from mjlearn.gym.spaces import ThrustScale, interface_spaces, observation_bounds, rl_observation
from mjlearn.models import DynamicsModel, load_model
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import ActionPipeline
from mjlearn.suite.flyer import TERMINATIONS, termination_codes


class StatePhysics:
    """What a task's `get_reward` reads of its physics (`state`, `position`), for a predicted state."""

    def __init__(self, state: np.ndarray):
        self._state = np.asarray(state, dtype=np.float64)

    def state(self) -> np.ndarray:
        return self._state.copy()

    def position(self) -> np.ndarray:
        return self._state[0:3].copy()


def env_model(model: DynamicsModel | str | os.PathLike[str], device: str = "cpu") -> DynamicsModel:
    """The model an env steps: a fitted DynamicsModel, or a model file read by `load_model`.

    Raises ModelFileError for a file `load_model` refuses or one made on another version of its robot's
    MJCF; ConfigError for a model of other variables than the 12-state, with a history window, or
    trained on other actions than thrusts in newtons.
    """
    if not isinstance(model, DynamicsModel):
        model = load_model(model, device=device)
    if not model.fitted:
        raise ConfigError(f"{model.name}: fit the model before flying an environment on it")
    if model.variables != STATE_NAMES:
        raise ConfigError(
            f"a model environment needs a model of the 12-state {list(STATE_NAMES)} (mjlearn collect "
            f"--obs full), got one of {list(model.variables)}"
        )
    if model.history:
        raise ConfigError(f"a model environment steps models without history, got history={model.history}")
    if model.action_unit != NEWTONS or model.channels:
        raise ConfigError(
            f"a model environment feeds thrusts in newtons alone, got a model of {model.action_unit} "
            f"actions and channels {list(model.channels)}"
        )
    return model


def predict(model: DynamicsModel, states: np.ndarray, thrusts: np.ndarray, members: list) -> np.ndarray:
    """(N, 12) next states of (N, 12) states and (N, nu) thrusts in one `predict` call, float64; `members`:
    each row's ensemble member (all None for a deterministic model)."""
    member = None if members[0] is None else torch.as_tensor(members, device=model.device)
    x = torch.as_tensor(np.array(states, np.float64), device=model.device)  # copies: inputs may be read-only
    u = torch.as_tensor(np.array(thrusts, np.float64), device=model.device)
    return model.predict(x, u, member=member).cpu().numpy().astype(np.float64)


class ModelEnv(gymnasium.Env):
    """A task flown on a fitted dynamics model behind the gymnasium API (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        model: DynamicsModel | str | os.PathLike[str],
        task: str = "hover",
        normalize_actions: bool = False,
        reward_type: str | None = None,
        time_limit: float | None = None,
        device: str = "cpu",
    ):
        """`model`: a fitted model or its file; the rest as `FlyerEnv`'s options of the same names.

        Raises what `env_model` raises; UnknownNameError for an unknown task or reward type, or a model
        of a robot mjlearn does not ship; ConfigError for a bad time limit or a robot that hovers at an
        end of an actuator's range (normalised).
        """
        reward_type = ("dense" if normalize_actions else "tolerance") if reward_type is None else reward_type
        if reward_type not in REWARD_TYPES:
            raise UnknownNameError("reward type", str(reward_type), REWARD_TYPES)
        if task not in suite.TASKS:
            raise UnknownNameError("task", str(task), suite.TASKS)
        self.model = env_model(model, device)
        self.robot = load_robot(self.model.robot)
        self.robot.identity.check(self.model.robot_identity, f"the {self.model.name} model", ModelFileError)
        self.task = suite.TASKS[task](self.robot)
        self.normalized, self.reward_type = bool(normalize_actions), reward_type
        self._scale = ThrustScale.for_robot(self.robot) if self.normalized else None
        self._bounds = observation_bounds(("state",), {"state": 12}, self.robot, self.task.target)
        self.observation_space, self.action_space = interface_spaces(
            self.normalized, self._bounds, self.robot
        )
        self.observation_names = STATE_NAMES
        self._dense = (
            DenseReward(self.robot, task, self.task.target, survival=reward_type == "survival")
            if reward_type != "tolerance"
            else None
        )
        seconds = _time_limit(time_limit, self.robot.control_dt).get(
            "time_limit", self.robot.param("episode_seconds")
        )
        self._max_steps = max(round(seconds / self.robot.control_dt), 1)
        self._ended = True  # no episode running: step needs a reset first
        self._pipeline, self._steps = None, 0  # set by reset()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed(seed)  # the task's RandomState, exactly as the MuJoCo ids seed it
        self._state = self.task.initial_state()
        self.task.draw_physics()  # consumed as a MuJoCo episode consumes it: later starts stay alike
        members = self.model.n_members
        self.member = int(self.np_random.integers(members)) if members > 1 else None
        delay = self.model.action_delay
        self._pipeline = ActionPipeline(delay, self.robot.hover_thrust) if delay else None
        self._steps, self._ended, self._clipped = 0, False, 0
        return self._observe(), self._info()

    def start_from(self, state: np.ndarray) -> np.ndarray:
        """Restart the episode (after a `reset`) from the 12-state `state` at time 0: MBPO's rollouts
        branch from real states. Returns its observation. Raises ConfigError for a state that is not
        12 finite numbers."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (12,) or not np.all(np.isfinite(state)):
            raise ConfigError(f"a model env starts from 12 finite state values, got shape {state.shape}")
        self._state = state.copy()
        self._steps, self._ended, self._clipped = 0, False, 0
        return self._observe()

    def step(self, action):
        """Raises gymnasium's ResetNeeded outside an episode, ActionError for an action of the wrong
        shape or not finite."""
        thrust = self.acting_thrust(action)
        return self.advance(predict(self.model, self._state[None], thrust[None], [self.member])[0], thrust)

    def acting_thrust(self, action) -> np.ndarray:
        """The (nu,) thrusts acting in this step for the decided `action`: mapped from [-1, 1] when
        normalised, through the action delay the model was fitted with, clipped to the actuator range."""
        applied = acting_action(action, self._ended, self._scale, self._pipeline, self._steps, self.robot.nu)
        clipped = self.robot.clip(applied)
        self._clipped += int(np.any(clipped != applied))
        return clipped

    def advance(self, next_state: np.ndarray, thrust: np.ndarray):
        """The step's (observation, reward, terminated, truncated, info) once the model predicted
        `next_state` under `thrust`; a non-finite prediction keeps the last state and ends the episode."""
        self._steps += 1
        code = int(termination_codes(next_state, self.robot, self.task.target))
        if code != 1:
            self._state = np.asarray(next_state, dtype=np.float64)
        terminated = code != 0
        truncated = not terminated and self._steps >= self._max_steps
        self._ended = terminated or truncated
        info = self._info()
        if self._ended:
            info["end_reason"] = TERMINATIONS[code - 1] if terminated else "time_limit"
        return self._observe(), self._reward(thrust, terminated, code == 1), terminated, truncated, info

    def _reward(self, thrust: np.ndarray, terminated: bool, diverged: bool) -> float:
        if self._dense is not None:
            return self._dense.step(self._state, thrust, self._max_steps - self._steps, terminated)
        return 0.0 if diverged else float(self.task.get_reward(StatePhysics(self._state)))

    def _observe(self) -> np.ndarray:
        return rl_observation(self._state, self._bounds) if self.normalized else self._state.copy()

    def _info(self) -> dict:
        time = self._steps * self.robot.control_dt
        return {
            "time": time,
            "clipped_actions": self._clipped,
            "member": -1 if self.member is None else self.member,
        }


def _check_count(num_envs) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ConfigError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    return num_envs


class ModelVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` ModelEnvs stepped in one `predict` call per step (gymnasium's next-step autoreset:
    the step after an episode ended resets that row and returns its first observation, reward 0)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self, model: DynamicsModel | str | os.PathLike[str], num_envs: int, task: str = "hover", **options
    ):
        """`options`: ModelEnv's (normalize_actions, reward_type, time_limit, device); raises what it
        raises, and ConfigError for a `num_envs` that is not a whole number >= 1."""
        self.num_envs = _check_count(num_envs)
        first = ModelEnv(model, task, **options)
        options.pop("device", None)
        self.envs = [first] + [ModelEnv(first.model, task, **options) for _ in range(num_envs - 1)]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = gymnasium.vector.utils.batch_space(first.observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(first.action_space, num_envs)
        self._ended = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        seeds = (
            [None if seed is None else seed + i for i in range(self.num_envs)]
            if not isinstance(seed, list)
            else seed
        )
        if len(seeds) != self.num_envs:
            raise ConfigError(f"reset needs one seed per env ({self.num_envs}), got {len(seeds)}")
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seeds[0])
        infos: dict = {}
        observations = []
        for i, (env, row_seed) in enumerate(zip(self.envs, seeds)):
            observation, info = env.reset(seed=row_seed, options=options)
            observations.append(observation)
            infos = self._add_info(infos, info, i)
        self._ended[:] = False
        return np.stack(observations), infos

    def start_from(self, states: np.ndarray) -> np.ndarray:
        """Restart every row (after a `reset`) from its row of (num_envs, 12) `states`, as
        `ModelEnv.start_from`; returns the observations. Raises ConfigError for another shape."""
        states = np.asarray(states, dtype=np.float64)
        if states.shape != (self.num_envs, 12):
            raise ConfigError(f"start_from needs ({self.num_envs}, 12) states, got {states.shape}")
        self._ended[:] = False
        return np.stack([env.start_from(state) for env, state in zip(self.envs, states)])

    def step(self, actions):
        """Raises ActionError for an action row of the wrong shape or not finite."""
        actions = np.asarray(actions)
        running = [i for i in range(self.num_envs) if not self._ended[i]]
        thrusts = {i: self.envs[i].acting_thrust(actions[i]) for i in running}
        if running:
            rows = [self.envs[i] for i in running]
            states = np.stack([env._state for env in rows])
            predicted = predict(
                self.envs[0].model,
                states,
                np.stack([thrusts[i] for i in running]),
                [env.member for env in rows],
            )
            predicted = dict(zip(running, predicted))
        observations, rewards = [], np.zeros(self.num_envs)
        terminated, truncated = np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool)
        infos: dict = {}
        for i, env in enumerate(self.envs):
            if self._ended[i]:
                observation, info = env.reset()
            else:
                observation, rewards[i], terminated[i], truncated[i], info = env.advance(
                    predicted[i], thrusts[i]
                )
            observations.append(observation)
            infos = self._add_info(infos, info, i)
        self._ended = terminated | truncated
        return np.stack(observations), rewards, terminated, truncated, infos


__all__ = ["ModelEnv", "ModelVectorEnv", "StatePhysics", "env_model", "predict"]
