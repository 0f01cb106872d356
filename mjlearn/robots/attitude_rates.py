"""Body rates read off a logged attitude, for a log without a gyro (the Ionocraft's): at a row, the
slope of the least-squares parabola in time through the Euler angles of it and the RATE_ROWS rows
before, turned into body rates.

Exact under a constant angular acceleration of each angle; at equal steps its noise is 0.56 x the
angle noise per step, against 2.55 for a three-point difference (the parabola through the last three
rows). Calibration's windows (mjlearn.calibration.shooting) and the physics model's starts
(mjlearn.models.physics) both start from it, so the two judge a twin from the same rates.
"""

from __future__ import annotations

import numpy as np

from mjlearn.robots.state import wrap_angle

RATE_ROWS = 7  # rows before a row that its body rates are read from, without a gyro


def rate_weights(durations: np.ndarray) -> np.ndarray:
    """(W, RATE_ROWS + 1) weights that turn a row's angle and the RATE_ROWS angles before it (each
    minus the row's) into the slope at the row of the least-squares parabola through them;
    `durations` (W, RATE_ROWS): the steps back from the row, in s."""
    times = -np.concatenate([np.zeros((len(durations), 1)), np.cumsum(durations, axis=1)], axis=1)
    design = np.stack([np.ones_like(times), times, times * times], axis=-1)  # (W, rows, 3)
    return np.linalg.pinv(design)[:, 1, :]


def attitude_rates(angles: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """(W, 3) body rates (rad/s) at W rows from their roll, pitch and yaw and those of the RATE_ROWS
    rows before, newest first: `angles` (W, RATE_ROWS + 1, 3) in rad, `durations` (W, RATE_ROWS) the
    steps back from each row in s. The Euler angles' rates become body rates at the row's attitude."""
    now = angles[:, 0]
    rates = np.einsum("wr,wra->wa", rate_weights(durations), wrap_angle(angles - now[:, None]))
    roll, pitch = now[:, 0], now[:, 1]
    droll, dpitch, dyaw = rates.T
    return np.stack(
        [
            droll - dyaw * np.sin(pitch),
            dpitch * np.cos(roll) + dyaw * np.cos(pitch) * np.sin(roll),
            -dpitch * np.sin(roll) + dyaw * np.cos(pitch) * np.cos(roll),
        ],
        axis=1,
    )
