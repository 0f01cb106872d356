"""Flight metrics: how well a flown trajectory holds the task, in the units a person reads."""

from __future__ import annotations

import numpy as np

from mjlearn.robots import Robot
from mjlearn.robots.state import tilt
from mjlearn.sim.loop import EpisodeRecord

FLY_OUT_ALTITUDE_BAND_M = 0.05  # fly-out must hold altitude within this of the hover height
FLY_OUT_TILT_LIMIT_RAD = np.deg2rad(30.0)  # and stay below this tilt
RECOVER_LIMIT_S = 1.0  # disturb: back within the hover bound this soon after the push
SATURATION_TOLERANCE = 1e-6  # of an actuator's range: a float32 bound rounded inward is off by ~1e-7


def flight_metrics(
    robot: Robot,
    task: str,
    states: np.ndarray,
    record: EpisodeRecord,
    target: np.ndarray,
    seconds: float,
    actions: np.ndarray,
    reference: np.ndarray | None = None,
    push_s: float | None = None,
) -> dict:
    """Metrics of one flight: `states` (T+1, 12) ground truth, `actions` (T, nu) as applied, `record`
    from the episode loop. `saturated_actions` counts the steps with an actuator at a bound of its
    range (flight controllers keep their actions inside it, so `clipped_actions` never sees their
    saturation); "at" within SATURATION_TOLERANCE of the range, as a planner's float32 thrusts sit
    just inside it. A tracking flight's `reference` ((T+1, 3), the reference at each state) is what
    positions are measured from (`tracking_rms_m`, `tracking_max_m`); a disturbed one's `push_s`
    (when the push landed) gives `recover_s` (`recovery`). The task's `metric_inputs` gives both."""
    offset = states[:, 0:3] - (target if reference is None else reference)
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
        return metrics
    bound = robot.param("hover_bound")
    metrics["hover_bound_m"] = bound
    metrics["success"] = bool(full_flight and metrics["pos_max_m"] <= bound)
    if reference is not None:
        metrics["tracking_rms_m"], metrics["tracking_max_m"] = metrics["pos_rms_m"], metrics["pos_max_m"]
    if push_s is not None:
        metrics.update(recovery(distance, bound, push_s, robot.control_dt))
        metrics["success"] = bool(full_flight and metrics["recovered"])
    return metrics


def recovery(distance: np.ndarray, bound: float, push_s: float, dt: float) -> dict:
    """`push_s`, `recover_s` (seconds from the push until the robot is within `bound` for the rest of
    the flight: 0 if it never left, inf if it never came back, nan if the flight ended before the
    push) and `recovered`: within the bound before the push and back within RECOVER_LIMIT_S after it.
    `distance` (T+1,) from the target at each control step."""
    times = dt * np.arange(len(distance))
    before, after = times <= push_s, times > push_s
    if not after.any():
        return {"push_s": float(push_s), "recover_s": float("nan"), "recovered": False}
    outside = np.flatnonzero(after & (distance > bound))
    if not outside.size:
        recover = 0.0
    elif outside[-1] == len(distance) - 1:
        recover = float("inf")
    else:
        recover = float(times[outside[-1] + 1] - push_s)
    held = bool(np.all(distance[before] <= bound))
    return {"push_s": float(push_s), "recover_s": recover, "recovered": held and recover <= RECOVER_LIMIT_S}
