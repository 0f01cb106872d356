"""Model-predictive control: at each control step, plan on a dynamics model and apply the first action.

The controller sees dynamics only through `TrajectoryDynamics.trajectories` (`mjlearn.mpc.dynamics.
make_dynamics` wraps a learned model or names the oracle), so the same code flies on a learned model
and on true physics. It never steps the simulator: the episode loop calls `act` once per control step.

On dynamics with history K (a model fitted with `history=K`), the controller keeps the last K
(observation, action) rows of the episode, its own decisions included, and plans on
`dynamics.with_history(window)`; before K decisions have been made the window is padded with the
episode's first row, and at the first decision (no past at all) each candidate's own first row pads
it, exactly as the training data's windows are built (mjlearn.data.history). On dynamics that plan
through the robot's control latency (a model fitted with `action_delay`), each row holds the action
that acted in its step (`TrajectoryDynamics.acting`), as that model's training rows do.

On a tracking task the observation holds the reference's next points (`reference`, (H + 1, 3)): the
objective follows them (`Objective.follow`) at each decision, so the planner costs each predicted
step against where the reference will be then.

A `guide` (observation -> (T, nu) thrusts, such as `LQRController.plan`) proposes one candidate per
decision; the planner scores it among its own samples.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners import Plan, Planner
from mjlearn.robots import Robot
from mjlearn.sim.loop import REFERENCE, observation_key
from mjlearn.suite.objectives import Objective


class MPCController:
    """Receding-horizon control through a planner; records latency, predictions and fallbacks.

    It plans from what the sensors give (the episode loop hands a controller the true state only on an
    ideal robot); `privileged` (the oracle's dynamics) has the loop hand it the whole observation, from
    which the oracle takes the true MuJoCo state.

    `latencies_ms` holds each decision's wall time; `predicted` each chosen plan's predicted states
    (T, d) (for plots of predicted vs flown); `fallbacks` counts decisions where the dynamics gave no
    finite cost for any candidate and the hover thrust was applied instead. `window()` is the history
    window the next decision will plan from (None without history or before the first decision).
    """

    def __init__(
        self,
        robot: Robot,
        dynamics: TrajectoryDynamics,
        planner: Planner,
        objective: Objective,
        observation_key: str | None = None,
        device: str | torch.device = "cpu",
        guide: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        """`dynamics`: what the planner predicts through (`mjlearn.mpc.dynamics.make_dynamics`); `guide`:
        the observation -> a (T, nu) plan scored among the candidates at each decision;
        `observation_key`: what it plans from (None: the episode loop's "measured", what the sensors
        give, or "state" in an observation without it).

        Raises ConfigError when it is not a TrajectoryDynamics, predicts other variables than the
        objective is over, or a guide is given to a planner that takes none.
        """
        if not isinstance(dynamics, TrajectoryDynamics):
            raise ConfigError(
                f"MPCController needs a TrajectoryDynamics (mjlearn.mpc.dynamics.make_dynamics), got "
                f"{type(dynamics).__name__}"
            )
        self.robot, self.planner, self.objective = robot, planner, objective
        self.dynamics = dynamics
        if tuple(self.dynamics.variables) != tuple(objective.variables):
            raise ConfigError(
                f"objective is over {list(objective.variables)} but the dynamics predict "
                f"{list(self.dynamics.variables)}: build the objective over the model's variables"
            )
        if guide is not None and not planner.guides:
            raise ConfigError(
                f"the {type(planner).__name__} takes no guide: choose random, cem, icem or mppi"
            )
        self.guide = guide
        self.key = observation_key
        self.privileged = dynamics.privileged  # the oracle's MPC reads the simulator's truth
        self.device = torch.device(device)
        self.hover = np.asarray(robot.hover_thrust, dtype=np.float64)
        self.history = int(dynamics.history)
        variables = tuple(objective.variables)
        self._yaw = variables.index("yaw") if "yaw" in variables else None  # a target's heading frame
        self.reset()

    def reset(self) -> None:
        self.objective.follow(None)  # until a tracking task's observation says otherwise
        self.planner.reset()
        self.dynamics.reset()
        self._last: tuple | None = None  # the last decision's (x, action, history window)
        self.latencies_ms: list[float] = []
        self.predicted: list[np.ndarray] = []
        self.fallbacks = 0
        self._first_row: np.ndarray | None = None  # the episode's first [observation, action]
        self._rows: deque[np.ndarray] = deque(maxlen=self.history)  # the last K of them

    def window(self) -> torch.Tensor | None:
        """(K, d + 4) rows [observation, action] before the next decision, oldest first, padded with
        the episode's first row; None without history or before the first decision."""
        if not self.history or self._first_row is None:
            return None
        missing = [self._first_row] * (self.history - len(self._rows))
        return torch.from_numpy(np.stack([*missing, *self._rows])).to(self.device)

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        start = time.perf_counter()
        x, window, guide = self.prepare(observation)
        with torch.inference_mode():
            plan = self.planner.plan(
                self.dynamics.with_history(window),
                self.objective,
                torch.from_numpy(x).to(self.device),
                guide,
            )
        return self.finish(plan, x, window, start)

    def prepare(
        self, observation: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, torch.Tensor | None, torch.Tensor | None]:
        """What a decision plans from: (x, the history window, the guide's plan), the dynamics having
        seen the observation and the last transition (`act` = prepare, plan, `finish`; lockstep flights,
        mjlearn.mpc.lockstep, plan K controllers' decisions in one call between the two).

        Raises ConfigError for an observation of the wrong shape."""
        key = self.key or observation_key(observation, "measured")
        x = np.array(observation[key], dtype=np.float64)  # our own: the caller's may be read-only or reused
        if x.shape != (len(self.dynamics.variables),):
            raise ConfigError(
                f"observation {key!r} has shape {x.shape}, expected ({len(self.dynamics.variables)},) "
                f"for variables {list(self.dynamics.variables)}"
            )
        self.dynamics.observe(observation)
        if self._last is not None:  # adaptive dynamics (an offset estimate) hear the transition
            last_x, last_action, last_window = self._last
            self.dynamics.observe_transition(last_x, last_action, x, last_window)
        reference = observation.get(REFERENCE)
        if reference is not None:  # a tracking task: cost each step against where the reference will be
            yaw = float(x[self._yaw]) if self._yaw is not None else 0.0
            self.objective.follow(reference, self.robot.control_dt, yaw)
        guide = None if self.guide is None else torch.from_numpy(self.guide(x))
        return x, self.window(), guide

    def finish(self, plan: Plan, x: np.ndarray, window: torch.Tensor | None, start: float) -> np.ndarray:
        """The action of `plan` (hover when it has no finite cost), remembered with x and the window for
        the next decision; its latency counted from `start` (perf_counter seconds)."""
        if plan.finite:
            action = self.robot.clip(plan.actions[0].cpu().numpy())
            self.predicted.append(plan.states.cpu().numpy())
        else:
            action = self.hover.copy()
            self.fallbacks += 1
            self.predicted.append(np.full((self.planner.config.horizon, x.size), np.nan))
        acting = self.dynamics.acting(action)  # what the model saw act in this step
        if self.history:
            row = np.concatenate([x, acting])
            self._first_row = row if self._first_row is None else self._first_row
            self._rows.append(row)
        self._last = (x.copy(), acting, window)
        self.latencies_ms.append(1e3 * (time.perf_counter() - start))
        return action

    @property
    def mpc_ms_median(self) -> float:
        """Median decision latency so far, in milliseconds (nan before the first decision)."""
        return float(np.median(self.latencies_ms)) if self.latencies_ms else float("nan")
