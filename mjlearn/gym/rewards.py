"""The gymnasium ids' rewards: the task's tolerance reward, or the MPC objective's own cost, negated.

`tolerance` (the raw ids' default): the dm_control task's reward, in [0, 1] each step (hover: 1 within a
robot length of the target, decaying outside, times uprightness).
`dense` (the normalised ids' default): minus the per-step cost of the MPC objective of the task
(`mjlearn.suite.objectives.make_objective(task, robot, STATE_NAMES, target)`: hover's position, attitude,
velocity, rate and effort terms with the robot-scaled weights the MPC flies with; fly-out's outward
term on top of them; track's position and velocity measured from the reference where it is then) on the true state after the step and the thrusts that acted in it. A step that
ends the episode (tilt, left the box, physics diverged) also pays, for each step left to the time
limit, the larger of its own cost and the crash cost: the cost of the worst place the robot could have
stayed (level with the flight box's corner, tipped to the tilt limit, at the hover thrust, at rest),
so that no crash scores better than staying at rest anywhere in the box. Without it, ending early would
cut the sum of negative rewards short; with the step's own cost alone a tilt crash near the target
would still win (the Crazyflie: 0.006 a step tipped at 45 degrees, against 0.04 hovering 20 cm off,
so a learner was paid to tip over at once). An objective that rewards moving away (fly-out's outward term)
has no crash cost: its ending step pays its own cost for the steps left where positive, and where
negative ending earns nothing for the steps not flown.
`survival`: the same objective in the form RL learners are trained on (mjlearn.policies.sb3_baselines):
each step flown earns 1 - cost / crash cost, and an ending step nothing more. Over an episode of N steps
whose ending step costs no more than the crash cost, the survival return is (dense return + N x crash
cost) / crash cost: the same ranking of flights, but every step's reward is Markov in the state (the
dense ending pays for the steps left, which no observation holds) and of order one (the dense ending
pays up to N x crash cost, 7000 on the Crazyflie, in one step, against 0.01-0.3 a step flown: a critic
fitted to that learns the crashes and nothing of the hover). Fly-out has no crash cost, so no survival
form.
"""

from __future__ import annotations

import numpy as np

from mjlearn.errors import ConfigError
from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES

REWARD_TYPES = ("tolerance", "dense", "survival")


def worst_state(robot: Robot, target: np.ndarray) -> np.ndarray:
    """The 12-state at rest at the flight box's corner above `target`, rolled to the tilt limit: the
    costliest place an episode can stay (the crash cost's state)."""
    state = np.zeros(len(STATE_NAMES))
    state[0:3] = np.asarray(target, dtype=np.float64) + np.asarray(robot.params["flight_box"], np.float64)
    state[STATE_NAMES.index("roll")] = robot.param("tilt_limit")
    return state


class DenseReward:
    """Minus the task's MPC objective per step, or its survival form (see the module docstring)."""

    def __init__(self, robot: Robot, task: str, target: np.ndarray, survival: bool = False):
        """Raises ConfigError for the survival form of an objective without a crash cost (fly-out)."""
        import torch  # with the objectives: only ids with a dense reward pay for the import

        from mjlearn.suite.objectives import make_objective

        self._torch = torch
        self.robot = robot
        self.objective = make_objective(task, robot, STATE_NAMES, target=target)
        rewards_leaving = any(term.sense == "max" for term in self.objective.terms)  # fly-out's
        self.crash_cost = (
            0.0 if rewards_leaving else self.cost(worst_state(robot, target), robot.hover_thrust)
        )
        if survival and not self.crash_cost > 0:
            raise ConfigError(
                f"the {task} objective rewards leaving and has no crash cost, so no survival reward: "
                f"use reward_type='dense'"
            )
        self.survival = bool(survival)

    def follow(self, reference, time: float, state: np.ndarray) -> None:
        """Measure the next step from a tracking task's reference (suite.references.Reference; None:
        the fixed target) where it is at `time`, its velocity too, in the heading of 12-state `state`."""
        if reference is not None:
            dt = self.robot.control_dt
            self.objective.follow(
                reference.points(time - dt, 3, dt), dt, float(state[STATE_NAMES.index("yaw")])
            )

    def cost(self, state: np.ndarray, thrust: np.ndarray) -> float:
        """The objective's cost of one step: 12-state `state` (after it) and the (nu,) thrusts `thrust`."""
        tensor = self._torch.tensor  # a copy: the robot's hover thrust is a read-only array
        states = tensor(np.asarray(state, dtype=np.float64)).view(1, 1, -1)
        actions = tensor(np.asarray(thrust, dtype=np.float64)).view(1, 1, -1)
        return float(self.objective.per_step(states, actions)[0, 0])

    def __call__(self, state: np.ndarray, thrust: np.ndarray, steps_left: int = 0) -> float:
        """The reward of a step; `steps_left`: steps to the time limit after an episode-ending step."""
        cost = self.cost(state, thrust)
        return -(cost + steps_left * max(cost, self.crash_cost))

    def step(self, state: np.ndarray, thrust: np.ndarray, steps_to_limit: int, terminated: bool) -> float:
        """The reward of an episode's step, `steps_to_limit` steps before its time limit: an ending
        (`terminated`) step pays for the steps left, as in `__call__` (the survival form: nothing)."""
        if self.survival:
            return 1.0 - self.cost(state, thrust) / self.crash_cost
        return self(state, thrust, max(steps_to_limit, 0) if terminated else 0)


__all__ = ["REWARD_TYPES", "DenseReward", "worst_state"]
