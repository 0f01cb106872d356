"""The attitude a flight controller reads: its onboard filter's estimate, not the raw sensor.

No flight controller flies on raw accelerometer tilt or raw motion-capture orientation: an onboard
filter integrates the gyro and pulls the result towards the absolute attitude reading with a time
constant tau (a complementary filter; the Crazyflie firmware's Mahony filter, `sensfusion6.c`, corrects
with Kp = 0.4 /s, tau = 2.5 s). Integrating the gyro carries the attitude through a step, so the
estimate's error follows the absolute reading's error n_k through the filter:
e_k = alpha e_{k-1} + (1 - alpha) n_k, alpha = tau / (tau + dt), dt the absolute reading's period.
White noise of std sigma becomes noise of std sigma sqrt((1 - alpha) / (1 + alpha)), correlated over tau.
Left out: the integrated gyro noise (sigma_gyro dt / sqrt(1 - alpha^2), ~1e-4 rad for the variants'
IMUs), the gyro's bias and the rounding of integrating Euler rates over a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjlearn.errors import ConfigError


@dataclass(frozen=True)
class AttitudeFilter:
    """A complementary filter's error model: time constant `tau` (s), absolute reading every `period` (s)."""

    tau: float
    period: float

    def __post_init__(self) -> None:
        for name in ("tau", "period"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"attitude filter {name} must be a finite number of seconds > 0, got {value!r}"
                )

    @property
    def alpha(self) -> float:
        """The weight of the gyro-propagated estimate at each absolute reading."""
        return self.tau / (self.tau + self.period)

    def stationary_std(self, reading_std: np.ndarray) -> np.ndarray:
        """The estimate's error std for absolute readings of std `reading_std`."""
        return np.asarray(reading_std, dtype=float) * math.sqrt((1.0 - self.alpha) / (1.0 + self.alpha))

    def error(
        self, previous: np.ndarray | None, elapsed: float, reading_std: np.ndarray, draw: np.ndarray
    ) -> np.ndarray:
        """The estimate's error `elapsed` seconds after `previous` (None: a draw of the settled filter),
        from standard normal `draw`s (the readings' own: one per reading, as for white noise)."""
        stationary = self.stationary_std(reading_std)
        if previous is None:
            return draw * stationary
        decay = self.alpha ** (max(elapsed, 0.0) / self.period)
        return decay * previous + math.sqrt(1.0 - decay**2) * stationary * draw
