"""MuJoCo's own linearisation at hover, in the 12-state and the control step.

`mujoco.mjd_transitionFD` gives the physics-step Jacobians in MuJoCo's tangent space
[dp, dtheta, dv_world, domega]. Composed over the n_substeps of a control step with the control
held (zero-order hold), A_c = A^n and B_c = sum_k A^k B. At hover (level attitude, zero velocity) the
tangent maps to the 12-state without rotation: body velocity = world velocity and the ZYX Euler-angle
changes = the rotation vector, so the map is a permutation. The result predicts x_{t+1} - x_hover,
and `delta_form` gives the change delta-x = (A_c - I) dx + B_c du that `lstsq` learns.

Integrators. The finite differences support Euler, implicit and implicitfast, not RK4
("mjd_transitionFD: RK4 integrator is not supported"; Menagerie's cf2 flies RK4): a robot on RK4 is
linearised on a copy of its model on the Euler integrator, at the same physics step
(`Linearization.integrator` says which one the Jacobians are of). At hover a command's direct effect
(thrust on the vertical velocity, a moment on its rate) is a constant acceleration, which both carry
alike (cf2: 1e-6 relative); a chained one (a moment through the tilt it builds on the horizontal
velocity) is off by O(1 / substeps) (cf2: 1 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES

# 12-state index of each tangent coordinate: [p (3), rotation vector (3), world velocity (3), omega (3)]
_TANGENT_TO_STATE = np.array([0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11])


@dataclass(frozen=True, eq=False)
class Linearization:
    """x_{t+1} - x* = A (x_t - x*) + B (u_t - u*) over one control step, at hover x*, u*."""

    A: np.ndarray  # (12, 12) state Jacobian over one control step
    B: np.ndarray  # (12, nu) action Jacobian over one control step
    state: np.ndarray  # (12,) the hover state x*
    action: np.ndarray  # (nu,) the hover thrusts u*
    integrator: str = "EULER"  # MuJoCo's integrator the Jacobians are of (RK4 is linearised on Euler)

    def delta_form(self) -> tuple[np.ndarray, np.ndarray]:
        """(A - I, B): the Jacobians of the change x_{t+1} - x_t, as `lstsq` fits them."""
        return self.A - np.eye(12), self.B


def hover_linearization(robot: Robot, eps: float = 1e-6) -> Linearization:
    """Centred finite-difference linearisation of one control step at hover (see module docstring)."""
    model = robot.model()  # a fresh copy: its integrator may be changed
    if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER  # the module docstring's "Integrators"
    data = mujoco.MjData(model)
    height = robot.param("hover_height")
    data.qpos[0:7] = (0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0)
    data.qvel[:] = 0.0
    data.ctrl[:] = 0.0
    actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in robot.actuators]
    data.ctrl[actuators] = robot.hover_thrust
    mujoco.mj_forward(model, data)
    n = 2 * model.nv + model.na
    a_step, b_step = np.zeros((n, n)), np.zeros((n, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, True, a_step, b_step, None, None)
    a_step, b_step = a_step[:12, :12], b_step[:12, actuators]
    a_control, b_control = np.eye(12), np.zeros((12, len(actuators)))
    for _ in range(robot.n_substeps):  # x_{k+1} = A x_k + B u with u held over the control step
        a_control, b_control = a_step @ a_control, a_step @ b_control + b_step
    to_state = np.zeros((12, 12))
    to_state[_TANGENT_TO_STATE, np.arange(12)] = 1.0
    state = np.zeros(12)
    state[STATE_NAMES.index("z")] = height
    return Linearization(
        A=to_state @ a_control @ to_state.T,
        B=to_state @ b_control,
        state=state,
        action=robot.hover_thrust.copy(),
        integrator=mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_"),
    )


def dominant_couplings(A: np.ndarray, B: np.ndarray, robot: Robot) -> dict[str, float]:
    """The couplings a hover model must get right, from delta-form Jacobians (A - I, B).

    tilt -> horizontal velocity (about g dt), collective thrust -> vertical velocity (dt / m per
    newton of each actuator) and differential thrust -> body rates (+-l dt / I).
    """
    s = STATE_NAMES.index
    roll_pattern, pitch_pattern = _torque_patterns(robot)
    return {
        "pitch->vx": float(A[s("vx"), s("pitch")]),
        "roll->vy": float(A[s("vy"), s("roll")]),
        "thrust->vz": float(B[s("vz")].mean()),
        "roll_torque->wx": float(B[s("wx")] @ roll_pattern),
        "pitch_torque->wy": float(B[s("wy")] @ pitch_pattern),
    }


def _torque_patterns(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Unit-norm thrust patterns that produce pure body-x and pure body-y torques."""
    inverse = np.linalg.pinv(robot.mixer)  # mixer rows: [T_z, tau_z, tau_y, tau_x]
    return tuple(inverse[:, row] / np.linalg.norm(inverse[:, row]) for row in (3, 2))


def expected_couplings(robot: Robot) -> dict[str, float]:
    """Small-angle textbook values of `dominant_couplings`, from the compiled model's parameters."""
    dt = robot.control_dt
    roll_pattern, pitch_pattern = _torque_patterns(robot)
    return {
        "pitch->vx": robot.gravity * dt,
        "roll->vy": -robot.gravity * dt,
        "thrust->vz": dt / robot.mass,
        "roll_torque->wx": float(robot.mixer[3] @ roll_pattern) * dt / robot.inertia[0],
        "pitch_torque->wy": float(robot.mixer[2] @ pitch_pattern) * dt / robot.inertia[1],
    }
