"""Control allocation: the actuator commands that make a body wrench [T_z, tau_z, tau_y, tau_x], for any
number of actuators, inside their limits.

The mixer M (4 x n, from MuJoCo's actuator forces: `mixer.thrust_mixer`) maps commands to the wrench.
Every control step first tries the exact pseudo-inverse u = M^+ w: the least-norm commands making w,
which for a square mixer (a quadrotor) are the only ones. When they leave the actuator range, a bounded
least-squares problem takes over, min ||W (M u - w)|| with low <= u <= high (scipy's BVLS, ~0.2 ms):
a wrench some commands in range can make is still made exactly (a hexarotor's spare rotors move into
range), and one none can is matched as well as the limits allow. W scales each row by the wrench range
the actuators span along it (newtons and newton-metres become fractions of what is reachable), with yaw
at YAW_PRIORITY: yaw gives way first, then thrust, roll and pitch share what is left.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from mjlearn.errors import ConfigError

YAW_PRIORITY = 0.1  # weight of the yaw row against thrust, roll and pitch when the limits bind
_YAW_ROW = 1  # rows of the mixer: [T_z, tau_z, tau_y, tau_x]


@dataclass(frozen=True, eq=False)
class Allocation:
    """Wrench -> commands of one robot (see the module docstring)."""

    mixer: np.ndarray  # (4, n) commands -> body wrench
    low: np.ndarray  # (n,) lower command limits
    high: np.ndarray  # (n,) upper command limits

    def __post_init__(self) -> None:
        n = self.mixer.shape[1] if self.mixer.ndim == 2 else -1
        if self.mixer.shape[0] != 4 or self.low.shape != (n,) or self.high.shape != (n,):
            raise ConfigError(
                f"allocation needs a (4, n) mixer and (n,) limits, got {self.mixer.shape}, "
                f"{self.low.shape} and {self.high.shape}"
            )
        if not np.all(self.low < self.high):
            raise ConfigError(f"allocation limits need low < high, got {self.low} and {self.high}")

    @functools.cached_property
    def pseudo_inverse(self) -> np.ndarray:
        """(n, 4) M^+: the least-norm commands per unit of each wrench component."""
        return np.linalg.pinv(self.mixer)

    @functools.cached_property
    def row_weights(self) -> np.ndarray:
        """(4,) W: each row over the wrench range the actuators span along it, yaw at YAW_PRIORITY."""
        reach = np.abs(self.mixer) @ (self.high - self.low)
        weights = np.where(reach > 0, 1.0 / np.where(reach > 0, reach, 1.0), 0.0)
        weights[_YAW_ROW] *= YAW_PRIORITY
        return weights

    def solve(self, wrench: np.ndarray) -> tuple[np.ndarray, bool]:
        """(commands (n,) inside the limits, whether the pseudo-inverse's were: False means the limits
        bound and the bounded least-squares answer was taken)."""
        commands = self.pseudo_inverse @ wrench
        if np.all(commands >= self.low) and np.all(commands <= self.high):
            return commands, True
        return self.bounded(wrench), False

    def commands(self, wrench: np.ndarray) -> np.ndarray:
        """(n,) commands inside the limits that make `wrench` (4,), or come closest (module docstring)."""
        return self.solve(wrench)[0]

    def bounded(self, wrench: np.ndarray) -> np.ndarray:
        """(n,) the bounded weighted least-squares commands for `wrench`, whatever the pseudo-inverse."""
        weights = self.row_weights
        result = lsq_linear(
            weights[:, None] * self.mixer, weights * wrench, bounds=(self.low, self.high), method="bvls"
        )
        return np.minimum(np.maximum(result.x, self.low), self.high)
