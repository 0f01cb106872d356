"""Model-predictive control: at each control step, plan on a dynamics model and apply the first action.

The controller sees dynamics only through `TrajectoryDynamics.trajectories` (`mjlearn.dynamics.
make_dynamics` wraps a learned model or names the oracle), so the same code flies on a learned model
and on true physics. It never steps the simulator: the rollout loop calls `act` once per control step.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np
import torch

from mjlearn.dynamics.base import TrajectoryDynamics
from mjlearn.errors import ConfigError
from mjlearn.objectives import Objective
from mjlearn.planners import Planner
from mjlearn.robots import Robot


class MPCController:
    """Receding-horizon control through a planner; records latency, predictions and fallbacks.

    `latencies_ms` holds each decision's wall time; `predicted` each chosen plan's predicted states
    (T, d) (for plots of predicted vs flown); `fallbacks` counts decisions where the dynamics gave no
    finite cost for any candidate and the hover thrust was applied instead.
    """

    def __init__(
        self,
        robot: Robot,
        dynamics: TrajectoryDynamics,
        planner: Planner,
        objective: Objective,
        observation_key: str = "state",
        device: str | torch.device = "cpu",
    ):
        """`dynamics`: what the planner predicts through (`mjlearn.dynamics.make_dynamics`).

        Raises ConfigError when it is not a TrajectoryDynamics or predicts other variables than the
        objective is over.
        """
        if not isinstance(dynamics, TrajectoryDynamics):
            raise ConfigError(
                f"MPCController needs a TrajectoryDynamics (mjlearn.dynamics.make_dynamics), got "
                f"{type(dynamics).__name__}"
            )
        self.robot, self.planner, self.objective = robot, planner, objective
        self.dynamics = dynamics
        if tuple(self.dynamics.variables) != tuple(objective.variables):
            raise ConfigError(
                f"objective is over {list(objective.variables)} but the dynamics predict "
                f"{list(self.dynamics.variables)}: build the objective over the model's variables"
            )
        self.key = observation_key
        self.device = torch.device(device)
        self.hover = np.asarray(robot.hover_thrust, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        self.planner.reset()
        self.dynamics.reset()
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # the last decision's (x, action)
        self.latencies_ms: list[float] = []
        self.predicted: list[np.ndarray] = []
        self.fallbacks = 0

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        start = time.perf_counter()
        x = np.asarray(observation[self.key], dtype=np.float64)
        if x.shape != (len(self.dynamics.variables),):
            raise ConfigError(
                f"observation {self.key!r} has shape {x.shape}, expected ({len(self.dynamics.variables)},) "
                f"for variables {list(self.dynamics.variables)}"
            )
        if self._last is not None:  # adaptive dynamics (an offset estimate) hear the transition
            self.dynamics.observe(*self._last, x)
        with torch.inference_mode():
            plan = self.planner.plan(self.dynamics, self.objective, torch.from_numpy(x).to(self.device))
        if plan.finite:
            action = np.clip(plan.actions[0].cpu().numpy(), self.robot.ctrl_low, self.robot.ctrl_high)
            self.predicted.append(plan.states.cpu().numpy())
        else:
            action = self.hover.copy()
            self.fallbacks += 1
            self.predicted.append(np.full((self.planner.config.horizon, x.size), np.nan))
        self._last = (x.copy(), action)
        self.latencies_ms.append(1e3 * (time.perf_counter() - start))
        return action

    @property
    def mpc_ms_median(self) -> float:
        """Median decision latency so far, in milliseconds (nan before the first decision)."""
        return float(np.median(self.latencies_ms)) if self.latencies_ms else float("nan")
