"""The gymnasium ids' rewards: the task's tolerance reward, or the MPC objective's own cost, negated.

`tolerance` (the raw ids' default): the dm_control task's reward, in [0, 1] each step (hover: 1 within a
robot length of the target, decaying outside, times uprightness).
`dense` (the normalised ids' default): minus the per-step cost of the MPC objective of the task
(`mjlearn.suite.objectives.make_objective(task, robot, STATE_NAMES, target)`: hover's position, attitude,
velocity, rate and effort terms with the robot-scaled weights the MPC flies with; fly-out's outward
term on top of them) on the true state after the step and the thrusts that acted in it. A step that
ends the episode (tilt, left the box, physics diverged) also pays its cost, where positive, for each
step left to the time limit, as if the robot stayed there: without it, ending early would cut the sum
of negative rewards short and a crash would score better than a long, imperfect hover; where the cost
is negative (fly-out's outward term outweighing the rest), ending earns nothing for the steps not flown.
"""

from __future__ import annotations

import numpy as np

from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES

REWARD_TYPES = ("tolerance", "dense")


class DenseReward:
    """Minus the task's MPC objective per step (see the module docstring)."""

    def __init__(self, robot: Robot, task: str, target: np.ndarray):
        import torch  # with the objectives: only ids with a dense reward pay for the import

        from mjlearn.suite.objectives import make_objective

        self._torch = torch
        self.objective = make_objective(task, robot, STATE_NAMES, target=target)

    def cost(self, state: np.ndarray, thrust: np.ndarray) -> float:
        """The objective's cost of one step: 12-state `state` (after it) and the (4,) thrusts `thrust`."""
        tensor = self._torch.tensor  # a copy: the robot's hover thrust is a read-only array
        states = tensor(np.asarray(state, dtype=np.float64)).view(1, 1, -1)
        actions = tensor(np.asarray(thrust, dtype=np.float64)).view(1, 1, -1)
        return float(self.objective.per_step(states, actions)[0, 0])

    def __call__(self, state: np.ndarray, thrust: np.ndarray, steps_left: int = 0) -> float:
        """The reward of a step; `steps_left`: steps to the time limit after an episode-ending step."""
        cost = self.cost(state, thrust)
        return -(cost + steps_left * max(cost, 0.0))

    def step(self, state: np.ndarray, thrust: np.ndarray, steps_to_limit: int, terminated: bool) -> float:
        """The reward of an episode's step, `steps_to_limit` steps before its time limit: an ending
        (`terminated`) step pays for the steps left, as in `__call__`."""
        return self(state, thrust, max(steps_to_limit, 0) if terminated else 0)


__all__ = ["REWARD_TYPES", "DenseReward"]
