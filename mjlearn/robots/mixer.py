"""The thrust-to-wrench mixer of eqs. (5)-(6), taken from MuJoCo's own actuator forces, and what its
rank says: thrust, roll and pitch must be independent to fly at all; yaw counts only when independent
of them too (`yaw_authority`)."""

from __future__ import annotations

import mujoco
import numpy as np

WRENCH_NAMES = ("T_z", "tau_z", "tau_y", "tau_x")  # row order of the mixer, as in eqs. (5)-(6)


def thrust_mixer(model: mujoco.MjModel, body_id: int, actuators: list[int]) -> np.ndarray:
    """Columns: the body-frame wrench [T_z, tau_z, tau_y, tau_x] per newton of each actuator.

    Taken from MuJoCo's own actuator forces (qfrc_actuator) at the identity attitude, where the free
    joint's translational forces are in the world frame = body frame and its torques in the body frame.
    An actuator with a first-order lag (filter dynamics) is taken at steady state: activation = control.
    """
    data = mujoco.MjData(model)
    mixer = np.zeros((4, len(actuators)))
    for column, actuator in enumerate(actuators):
        mujoco.mj_resetData(model, data)
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        scale = float(model.actuator_ctrlrange[actuator, 1]) or 1.0
        data.ctrl[actuator] = scale
        if model.actuator_actadr[actuator] >= 0:
            data.act[model.actuator_actadr[actuator]] = scale
        mujoco.mj_forward(model, data)
        force, torque = data.qfrc_actuator[0:3] / scale, data.qfrc_actuator[3:6] / scale
        mixer[:, column] = (force[2], torque[2], torque[1], torque[0])
    return mixer


# Rows of the mixer by what they mean, as the errors and `mjlearn robots` name them.
DIRECTIONS = {"T_z": "thrust", "tau_z": "yaw", "tau_y": "pitch", "tau_x": "roll"}
_TOLERANCE = 1e-6  # a row whose part outside the others' span is below this fraction of it depends on them


def dependence(mixer: np.ndarray, row: str, on: tuple[str, ...]) -> str | None:
    """None when wrench component `row` can be commanded independently of the rows `on`; else why not,
    in words ("no yaw torque", "yaw not independent of roll").

    Compares the row with its least-squares fit by the others: rows have different units (newtons,
    newton-metres), so the residual is taken relative to the row itself.
    """
    index = {name: i for i, name in enumerate(WRENCH_NAMES)}
    target = mixer[index[row]]
    norm = float(np.linalg.norm(target))
    if norm == 0.0:
        return "no thrust" if row == "T_z" else f"no {DIRECTIONS[row]} torque"
    others = mixer[[index[name] for name in on]]
    coefficients = np.linalg.lstsq(others.T, target, rcond=None)[0]
    if np.linalg.norm(target - coefficients @ others) > _TOLERANCE * norm:
        return None
    parts = [
        DIRECTIONS[name]
        for name, c, r in zip(on, coefficients, others)
        if abs(c) * np.linalg.norm(r) > _TOLERANCE * norm
    ]
    return f"{DIRECTIONS[row]} not independent of {' and '.join(parts)}"


def yaw_dependence(mixer: np.ndarray) -> str | None:
    """None when yaw torque can be commanded on its own; else why not (Ionocraft: "no yaw torque"; Menagerie's
    X2, whose yaw gears follow its roll arms: "yaw not independent of roll")."""
    return dependence(mixer, "tau_z", ("T_z", "tau_y", "tau_x"))


def missing_directions(mixer: np.ndarray) -> list[str]:
    """What keeps thrust, roll and pitch from being commanded independently (empty when nothing)."""
    rows = ("T_z", "tau_x", "tau_y")
    found = [dependence(mixer, row, tuple(r for r in rows if r != row)) for row in rows]
    return [reason for reason in found if reason is not None]
