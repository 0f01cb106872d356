"""MuJoCo's own linearisation at hover, in the 12-state (and the actuators' own states) and the control step.

`mujoco.mjd_transitionFD` gives the physics-step Jacobians in MuJoCo's tangent space
[dp, dtheta, dv_world, domega]. Composed over the n_substeps of a control step with the control
held (zero-order hold), A_c = A^n and B_c = sum_k A^k B. At hover (level attitude, zero velocity) the
tangent maps to the 12-state without rotation: body velocity = world velocity and the ZYX Euler-angle
changes = the rotation vector, so the map is a permutation. The result predicts x_{t+1} - x_hover,
and `delta_form` gives the change delta-x = (A_c - I) dx + B_c du that `lstsq` learns.

Actuator dynamics. A lagging motor (`dyntype="filter"`: its thrust is MuJoCo's activation, data.act)
is linearised with its activation at the hover thrust, the motors at steady state, as an episode
starts; its activation is a state after the twelve. With a control latency of L steps the L commands
on their way (the one acting next first) are states too: z = [x (12), act (na), pending (L nu)],
z' = A z + B u, the pipeline shifting by one each step and the new command entering at its end. A
controller cannot measure those states, but it knows them from what it sent (`Linearization.internal`
of them: the LQR's observer of its own commands, `controllers.lqr`).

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
from mjlearn.suite.flyer import set_hover_activation

# 12-state index of each tangent coordinate: [p (3), rotation vector (3), world velocity (3), omega (3)]
_TANGENT_TO_STATE = np.array([0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11])


@dataclass(frozen=True, eq=False)
class Linearization:
    """z_{t+1} - z* = A (z_t - z*) + B (u_t - u*) over one control step, at hover z*, u*: z is the
    12-state, then `lagged` activations and `latency` x nu pending commands (the module docstring)."""

    A: np.ndarray  # (n, n) state Jacobian over one control step, n = 12 + internal
    B: np.ndarray  # (n, nu) action Jacobian over one control step
    state: np.ndarray  # (12,) the hover state x*
    action: np.ndarray  # (nu,) the hover thrusts u*
    integrator: str = "EULER"  # MuJoCo's integrator the Jacobians are of (RK4 is linearised on Euler)
    lagged: int = 0  # activation states after the twelve (one per lagging actuator)
    latency: int = 0  # control steps of commands in the pipeline, nu states each, after the activations

    @property
    def internal(self) -> int:
        """States beyond the twelve: what a controller knows only from the commands it sent."""
        return self.A.shape[0] - 12

    def delta_form(self) -> tuple[np.ndarray, np.ndarray]:
        """(A - I, B) on the 12-state, as `lstsq` fits them (exact for a robot without internal states)."""
        return self.A[:12, :12] - np.eye(12), self.B[:12]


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
    set_hover_activation(model, data, robot)
    mujoco.mj_forward(model, data)
    n = 2 * model.nv + model.na
    a_step, b_step = np.zeros((n, n)), np.zeros((n, model.nu))
    mujoco.mjd_transitionFD(model, data, eps, True, a_step, b_step, None, None)
    acts = [2 * model.nv + model.actuator_actadr[i] for i in actuators if model.actuator_actadr[i] >= 0]
    rows = np.r_[np.arange(12), acts].astype(int)
    a_step, b_step = a_step[np.ix_(rows, rows)], b_step[np.ix_(rows, actuators)]
    a_control, b_control = np.eye(rows.size), np.zeros((rows.size, len(actuators)))
    for _ in range(robot.n_substeps):  # x_{k+1} = A x_k + B u with u held over the control step
        a_control, b_control = a_step @ a_control, a_step @ b_control + b_step
    to_state = np.eye(rows.size)
    to_state[:12, :12] = 0.0
    to_state[_TANGENT_TO_STATE, np.arange(12)] = 1.0
    a, b = _through_latency(to_state @ a_control @ to_state.T, to_state @ b_control, robot.control_latency)
    state = np.zeros(12)
    state[STATE_NAMES.index("z")] = height
    return Linearization(
        A=a,
        B=b,
        state=state,
        action=robot.hover_thrust.copy(),
        integrator=mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_"),
        lagged=len(acts),
        latency=robot.control_latency,
    )


def _through_latency(a: np.ndarray, b: np.ndarray, latency: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of [s, p_1 .. p_L] from the physics' s' = a s + b p_1: p_1 acts this step, p_i' = p_(i+1),
    and the new command becomes p_L' (the module docstring's pipeline)."""
    if latency == 0:
        return a, b
    n, nu = b.shape
    size = n + latency * nu
    a_full, b_full = np.zeros((size, size)), np.zeros((size, nu))
    a_full[:n, :n], a_full[:n, n : n + nu] = a, b
    a_full[n : size - nu, n + nu :] = np.eye((latency - 1) * nu)
    b_full[size - nu :] = np.eye(nu)
    return a_full, b_full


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
