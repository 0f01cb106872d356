"""Flight metrics: how well a flown trajectory holds the task, in the units a person reads."""

from __future__ import annotations

import numpy as np

from mjlearn.robots import Robot
from mjlearn.robots.state import tilt
from mjlearn.sim.loop import EpisodeRecord

FLY_OUT_ALTITUDE_BAND_M = 0.05  # fly-out must hold altitude within this of the hover height
FLY_OUT_TILT_LIMIT_RAD = np.deg2rad(30.0)  # and stay below this tilt
SATURATION_TOLERANCE = 1e-6  # of an actuator's range: a float32 bound rounded inward is off by ~1e-7


def flight_metrics(
    robot: Robot,
    task: str,
    states: np.ndarray,
    record: EpisodeRecord,
    target: np.ndarray,
    seconds: float,
    actions: np.ndarray,
) -> dict:
    """Metrics of one flight: `states` (T+1, 12) ground truth, `actions` (T, 4) as applied, `record`
    from the rollout loop. `saturated_actions` counts the steps with an actuator at a bound of its
    range (flight controllers keep their actions inside it, so `clipped_actions` never sees their
    saturation); "at" within SATURATION_TOLERANCE of the range, as a planner's float32 thrusts sit
    just inside it."""
    offset = states[:, 0:3] - target
    distance = np.linalg.norm(offset, axis=1)
    tilts = tilt(states[:, 6:9])
    yaw = np.unwrap(states[:, 8])
    full_flight = record.end_reason == "time_limit" and record.seconds >= seconds - 0.5 * robot.control_dt
    metrics = {
        "seconds_aloft": float(record.seconds),
        "end_reason": record.end_reason,
        "pos_rms_m": float(np.sqrt(np.mean(distance**2))),
        "pos_max_m": float(distance.max()),
        "alt_rms_m": float(np.sqrt(np.mean(offset[:, 2] ** 2))),
        "alt_max_m": float(np.abs(offset[:, 2]).max()),
        "tilt_rms_rad": float(np.sqrt(np.mean(tilts**2))),
        "tilt_max_rad": float(tilts.max()),
        "yaw_drift_rad": float(yaw[-1] - yaw[0]),
        "clipped_actions": int(record.clipped_actions),
    }
    margin = SATURATION_TOLERANCE * (robot.ctrl_high - robot.ctrl_low)
    at_bound = (actions <= robot.ctrl_low + margin) | (actions >= robot.ctrl_high - margin)
    metrics["saturated_actions"] = int(np.any(at_bound, axis=-1).sum())
    if task == "fly-out":
        outward = np.linalg.norm(offset[:, 0:2], axis=1)
        metrics["outward_m"] = float(outward[-1])
        metrics["success"] = bool(
            full_flight
            and metrics["alt_max_m"] <= FLY_OUT_ALTITUDE_BAND_M
            and metrics["tilt_max_rad"] <= FLY_OUT_TILT_LIMIT_RAD
            and outward[-1] > outward[0]
        )
    else:
        metrics["hover_bound_m"] = robot.param("hover_bound")
        metrics["success"] = bool(full_flight and metrics["pos_max_m"] <= robot.param("hover_bound"))
    return metrics
