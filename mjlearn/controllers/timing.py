"""Decision timing: the wall time of every `act`, measured the same way for every kind of controller."""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from mjlearn.sim.loop import Controller


class TimedController:
    """Wraps a controller and records each decision's wall time in milliseconds (`latencies_ms`)."""

    def __init__(self, controller: Controller):
        self.controller = controller
        self.privileged = bool(getattr(controller, "privileged", False))  # what the loop hands it
        self.latencies_ms: list[float] = []

    def reset(self) -> None:
        self.latencies_ms = []
        self.controller.reset()

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        start = time.perf_counter()
        action = self.controller.act(observation)
        self.latencies_ms.append(1e3 * (time.perf_counter() - start))
        return action

    @property
    def decision_ms_median(self) -> float:
        """Median decision time so far, in milliseconds (nan before the first decision)."""
        return float(np.median(self.latencies_ms)) if self.latencies_ms else float("nan")
