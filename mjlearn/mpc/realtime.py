"""Real-time MPC: the samples a decision can afford within the robot's control period, on this machine.

A flight's default N is fixed, so that a seed gives the same flight on every machine. In real-time
mode (`mjlearn run --realtime`) a short calibration before the flight times the controller's decision
at its configured N and then at halves of it, down to `MIN_SAMPLES`, and flies the largest N whose
median decision fits the period (times `MARGIN`, headroom for the spread of single decisions). When
even the smallest N misses it, the flight plans with that N and says so: no N flies in real time here.
The calibration plans from the robot's hover state (sensors, pending actions and all at hover); the
controller is reset before the flight.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError
from mjlearn.mpc.controller import MPCController
from mjlearn.robots.state import STATE_NAMES

MIN_SAMPLES = 16  # the fewest candidates a real-time decision plans with
MARGIN = 0.8  # a median decision within this fraction of the control period counts as real time
DECISIONS = 7  # timed decisions per N (after two that warm its buffers)


@dataclass(frozen=True)
class Calibration:
    """What the real-time calibration measured and chose."""

    samples: int  # N the flight plans with
    configured: int  # N it was configured with
    decision_ms: float  # median decision time at `samples`
    period_ms: float  # the robot's control period
    meets_period: bool  # whether decision_ms <= MARGIN x period_ms
    tried: tuple[tuple[int, float], ...]  # (N, median decision ms) in the order timed

    def to_json(self) -> dict:
        return {**dataclasses.asdict(self), "tried": {str(n): ms for n, ms in self.tried}, "margin": MARGIN}


def with_samples(controller: MPCController, samples: int) -> None:
    """Give the controller's planner `samples` candidates (CEM's elites at most that many), afresh."""
    planner = controller.planner
    config = dataclasses.replace(planner.config, samples=samples, elites=min(planner.config.elites, samples))
    controller.planner = type(planner)(planner.robot, config)


def _hover_observation(controller: MPCController) -> dict[str, np.ndarray]:
    """Every sensed entry at the robot's hover state, the pending actions at hover thrust."""
    robot = controller.robot
    x = np.zeros(len(STATE_NAMES))
    x[2] = robot.param("hover_height")
    pending = np.tile(robot.hover_thrust, (robot.control_latency, 1))
    return {"state": x, "measured": x, "estimate": x, "pending_actions": pending}


def _median_ms(controller: MPCController, observation: dict[str, np.ndarray]) -> float:
    controller.reset()
    times = []
    for index in range(DECISIONS + 2):
        start = time.perf_counter()
        controller.act(observation)
        if index >= 2:
            times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times))


def calibrate(controller: MPCController, period_s: float) -> Calibration:
    """Size the controller's samples to `period_s` (see the module docstring); the controller is left
    with the chosen N and reset. Raises ConfigError for a controller whose observation is not the
    12-state (the calibration plans from hover)."""
    if tuple(controller.dynamics.variables) != STATE_NAMES:
        raise ConfigError("--realtime calibrates on the 12-state; this MPC plans over other variables")
    configured = controller.planner.config.samples
    budget = MARGIN * 1e3 * period_s
    observation = _hover_observation(controller)
    tried: list[tuple[int, float]] = []
    n = configured
    while True:
        with_samples(controller, n)
        tried.append((n, _median_ms(controller, observation)))
        if tried[-1][1] <= budget or n <= MIN_SAMPLES:
            break
        n = max(MIN_SAMPLES, n // 2)
    controller.reset()
    return Calibration(
        samples=n,
        configured=configured,
        decision_ms=tried[-1][1],
        period_ms=1e3 * period_s,
        meets_period=tried[-1][1] <= budget,
        tried=tuple(tried),
    )
