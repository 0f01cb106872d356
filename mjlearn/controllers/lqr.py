"""Infinite-horizon discrete LQR at hover, on MuJoCo's own linearisation or on a fitted linear model.

The classical baseline beside the MPC: u = u* + du_ss - K (xi - xi_ss), with K from the discrete
algebraic Riccati equation (`scipy.linalg.solve_discrete_are`) of a control step's (A, B). The model
is either MuJoCo's linearisation at hover (`mjlearn.sim.linearize.hover_linearization`, mjd_transitionFD
composed over the control step) or a least-squares fit x_{t+1} - x_t = A x + B u + c (the seed's
sec. III.D idea of controlling a fitted linear model).

Coordinates. The controller acts on the hover error xi: the position error rotated into the heading
frame (by -yaw), body velocity, roll, pitch, yaw (wrapped) and body rates. A linearisation at yaw 0
then holds at any heading, which matters for a robot whose yaw drifts.

Yaw. A robot without yaw authority (the Ionocraft: no thrust pattern makes a yaw torque) has an
unactuated yaw / yaw-rate pair, a double integrator at eigenvalue 1 that no gain can move: (A, B) is
not stabilisable and the Riccati equation has no solution. Those two states are left out of the
design (their gains are zero); yaw still enters through the heading frame.

Weights. Bryson's rule: each state's and input's weight is one over the square of its largest
acceptable value, taken from the robot's derived settings (`mjlearn.robots.settings`: position the
robot's length L, velocity sqrt(g L) / 4, roll and pitch (and yaw) the tilt limit x 2 / pi, rates 1.5
per falling time 4 sqrt(L / g), yaw rate the tilt scale per second, each actuator's command its
headroom min(u* - low, high - u*) from hover), normalised so a position error costs 1 per m^2: the
hover objective's units, so the cost-to-go can serve as the MPC's terminal cost. For a tilt limit of 45
degrees and a hover thrust at most half the range these are the hover objective's own state weights
(`objectives.hover_weights`), so the LQR and the MPC minimise the same state cost there.
`effort_lengths` scales the input weights (the MPC's effort term, 0.1 L, is only a tiebreak among
sampled candidates; as an LQR weight it makes gains that saturate the thrusters). The linear design
knows no actuator limit, so an actuator whose RMS command at the task's initial-state noise (one std
per state) would exceed its headroom has its weight raised by that ratio squared until it does not
(`lqr_gain`, at most SATURATION_ROUNDS times): Menagerie's cf2, whose moments reach 1e-5 N m at full
command, gets its roll and pitch moment weights 1.6x Bryson's from the starts `robots.start_spread`
narrows for it (~1200x from the unnarrowed ones); the shipped robots' commands stay within their
headroom (0.4-0.8 of it), their weights Bryson's.

Actuator dynamics. On a robot whose motors lag (`dyntype="filter"`) or whose commands act after a
control latency, MuJoCo's linearisation has states beyond the twelve (`Linearization.internal`: each
lagging motor's thrust, then the commands in the pipeline), and the LQR is designed on all of them
(their state weight zero: they cost through the states they move). No sensor reads them; the
controller knows them from what it sent: it propagates them through the linearisation's own rows from
each command it gives (an observer of its own commands, exact for MuJoCo's linear filter and the
pipeline's shift; a realistic variant's motors, each drawn up to 10 % off the file's time constant,
follow it within that). Without that lag in the design the 12-state pair (A, B) of such a robot is
not stabilisable ("(A, B) is not stabilisable").

Steady state. A model that drifts at hover (lstsq's constant c evaluated there, or the offset-free
estimate d of its one-step error) hovers at its own equilibrium: the cheapest state and thrust offsets
(xi_ss, du_ss) under Q and R with zero position error and (A - I) xi_ss + B du_ss + r + d = 0 on the
design states. MuJoCo's linearisation has r = 0, so without an offset estimate xi_ss = 0, du_ss = 0.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import torch

from mjlearn.errors import ConfigError, check_positive
from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.dynamics.offset import OffsetEstimate
from mjlearn.robots import Robot
from mjlearn.robots.settings import robot_settings, thrust_headroom
from mjlearn.robots.state import ANGLE_NAMES, STATE_NAMES, wrap_angle
from mjlearn.sim.linearize import Linearization
from mjlearn.sim.loop import REFERENCE, observation_key
from mjlearn.suite.references import feedforward, tilt_setpoints

_POSITION = np.arange(3)
_YAW, _YAW_RATE = STATE_NAMES.index("yaw"), STATE_NAMES.index("wz")
_ANGLES = np.array([STATE_NAMES.index(n) for n in ANGLE_NAMES])
SATURATION_ROUNDS = 16  # at most this many raises of the input weights where the commands saturate
_FOLLOWED = np.arange(3, 8)  # velocity, roll and pitch: what a tracking reference sets besides position


@dataclass(frozen=True)
class LQRConfig:
    """The LQR's effort weight and its optional offset-free correction."""

    effort_lengths: float = 1.0  # an actuator's full headroom costs like this many lqr_position of error
    offset_window: int | None = (
        None  # None: plain LQR; k: hover at the model's equilibrium under its mean one-step error over the last k steps
    )

    def __post_init__(self) -> None:
        check_positive("LQR effort_lengths", self.effort_lengths)
        window = self.offset_window
        if window is not None and (not isinstance(window, int) or isinstance(window, bool) or window < 1):
            raise ConfigError(f"LQR offset_window must be None or a whole number >= 1, got {window!r}")


@dataclass(frozen=True, eq=False)
class HoverModel:
    """z_{t+1} = A z_t + B (u_t - u*) + [r, 0] over one control step, around hover: z is the 12-state
    error xi, then any internal states (motor activations, pending commands: the module docstring)."""

    A: np.ndarray  # (n, n), n = 12 + internal states
    B: np.ndarray  # (n, nu)
    drift: np.ndarray  # (12,) r: the change the model predicts at the hover point with hover thrust
    action: np.ndarray  # (nu,) u*, the hover thrusts the model is linearised about
    source: str  # what the model is: "mujoco" (the linearisation) or "lstsq"

    @property
    def internal(self) -> int:
        """States beyond the twelve, known from the commands sent rather than measured."""
        return self.A.shape[0] - 12

    @classmethod
    def from_linearization(cls, linearization: Linearization) -> HoverModel:
        """MuJoCo's linearisation at hover, its actuator states included: no drift by construction."""
        return cls(linearization.A, linearization.B, np.zeros(12), linearization.action.copy(), "mujoco")

    @classmethod
    def from_delta_model(
        cls,
        A: np.ndarray,
        B: np.ndarray,
        c: np.ndarray,
        robot: Robot,
        target: np.ndarray,
        source: str = "lstsq",
    ) -> HoverModel:
        """A fitted x_{t+1} - x_t = A x + B u + c over the 12-state, re-centred at the hover point `target`.

        Raises ConfigError for matrices of the wrong shape or with NaN/inf.
        """
        A, B, c = (np.asarray(m, dtype=np.float64) for m in (A, B, c))
        if A.shape != (12, 12) or B.shape != (12, robot.nu) or c.shape != (12,):
            raise ConfigError(
                f"an LQR needs a linear model over the 12-state (A 12x12, B 12x{robot.nu}, c 12), got A {A.shape}, "
                f"B {B.shape}, c {c.shape}: fit lstsq on the full observation set"
            )
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(c))):
            raise ConfigError("the linear model's A, B or c holds NaN or inf")
        hover_state = np.zeros(12)
        hover_state[_POSITION] = target
        action = np.array(robot.hover_thrust, dtype=np.float64)
        return cls(np.eye(12) + A, B, A @ hover_state + B @ action + c, action.copy(), source)

    @classmethod
    def from_dynamics(
        cls, dynamics: TrajectoryDynamics, robot: Robot, target: np.ndarray, source: str = "dynamics"
    ) -> HoverModel:
        """Central finite differences of one control step of any trajectory dynamics at hover at `target`
        (a learned model's own linearisation; on the oracle, MuJoCo's). Steps are a tenth of the task's
        initial-state noise per state and of the exploration sigma per thrust, where the data lives.

        Raises ConfigError unless the dynamics predict the 12-state.
        """
        if tuple(dynamics.variables) != STATE_NAMES:
            raise ConfigError(
                f"a hover linearisation needs dynamics over the 12-state, got {list(dynamics.variables)}"
            )
        hover_state = np.zeros(12)
        hover_state[_POSITION] = target
        action = np.array(robot.hover_thrust, dtype=np.float64)
        noise = [robot.param(f"init_{kind}_noise") for kind in ("position", "velocity", "angle", "rate")]
        state_steps = 0.1 * np.repeat(noise, 3)
        action_step = 0.1 * robot.param("exploration_sigma")

        def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:  # (n, 12) states, (n, nu) thrusts, one each
            rows = [
                dynamics.trajectories(torch.as_tensor(xi), torch.as_tensor(ui)[None, None])
                for xi, ui in zip(x, u)
            ]
            return np.concatenate([r.states[:, 0].double().cpu().numpy() for r in rows])

        eye = np.eye(12)
        with torch.inference_mode():
            ahead = step(hover_state + eye * state_steps[:, None], np.tile(action, (12, 1)))
            behind = step(hover_state - eye * state_steps[:, None], np.tile(action, (12, 1)))
            nu = robot.nu
            pushed = step(
                np.tile(hover_state, (2 * nu, 1)),
                action + np.concatenate([np.eye(nu), -np.eye(nu)]) * action_step,
            )
            still = step(hover_state[None], action[None])[0]
        change = ahead - behind
        change[:, _ANGLES] = wrap_angle(change[:, _ANGLES])
        A = (change / (2.0 * state_steps[:, None])).T
        B = ((pushed[:nu] - pushed[nu:]) / (2.0 * action_step)).T
        drift = still - hover_state
        drift[_ANGLES] = wrap_angle(drift[_ANGLES])
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(drift))):
            raise ConfigError(f"the {source} dynamics predict NaN or inf at hover: no linearisation")
        return cls(A, B, drift, action, source)


@dataclass(frozen=True, eq=False)
class LQRGain:
    """The Riccati solution on the design states and the closed loop it makes."""

    K: np.ndarray  # (nu, 12 + internal) feedback gain; zero columns for states left out of the design
    P: np.ndarray  # (n, n) cost-to-go on the design states
    design: np.ndarray  # indices of the design states in the model's state (the internal ones last)
    eigenvalues: np.ndarray  # (n,) of A - B K on the design states: inside the unit circle
    r: np.ndarray  # (nu,) the input weights it was designed with (Bryson's, raised where they saturate)

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.eigenvalues).max())


def design_states(robot: Robot, internal: int = 0) -> np.ndarray:
    """The states the LQR controls: all twelve, less yaw and yaw rate for a robot without yaw authority,
    then the `internal` ones."""
    left_out = () if robot.has_yaw_authority else (_YAW, _YAW_RATE)
    return np.array([i for i in range(12 + internal) if i not in left_out])


def lqr_weights(robot: Robot, config: LQRConfig = LQRConfig()) -> tuple[np.ndarray, np.ndarray]:
    """(q (12,), r (nu,)): Bryson's diagonal state and input weights (see the module docstring)."""
    s = robot_settings(robot)
    position = float(s["lqr_position"])
    tilt, rate = float(s["lqr_tilt"]), float(s["lqr_rate"])
    yaw, yaw_rate = (tilt, float(s["lqr_yaw_rate"])) if robot.has_yaw_authority else (np.inf, np.inf)
    largest = [*[position] * 3, *[float(s["lqr_velocity"])] * 3, tilt, tilt, yaw, rate, rate, yaw_rate]
    q = (position / np.array(largest)) ** 2
    return q, (config.effort_lengths * position / input_limits(robot)) ** 2


def input_limits(robot: Robot) -> np.ndarray:
    """(nu,) Bryson's largest acceptable command offset per actuator: lqr_headroom x its headroom."""
    return float(robot_settings(robot)["lqr_headroom"]) * thrust_headroom(robot)


def start_spread(robot: Robot) -> np.ndarray:
    """(12,) the task's initial-state noise, one std per state (position, velocity, angle, rate)."""
    kinds = ("position", "velocity", "angle", "rate")
    return np.repeat([robot.param(f"init_{kind}_noise") for kind in kinds], 3)


def lqr_gain(robot: Robot, model: HoverModel, config: LQRConfig = LQRConfig()) -> LQRGain:
    """The infinite-horizon discrete LQR gain of `model` with `lqr_weights`, each input's weight raised
    while its RMS command at the task's initial-state noise exceeds its limit (the module docstring).

    Raises ConfigError when the model is not stabilisable on the design states (the Riccati equation
    has no stabilising solution).
    """
    design = design_states(robot, model.internal)
    q, r = lqr_weights(robot, config)
    q, spread = (np.r_[v, np.zeros(model.internal)][design] for v in (q, start_spread(robot)))
    limits = input_limits(robot)
    for _ in range(SATURATION_ROUNDS):
        k, p, eigenvalues = _riccati(robot, model, design, np.diag(q), r)
        overshoot = np.sqrt(((k * spread) ** 2).sum(axis=1)) / limits
        if np.all(overshoot <= 1.0):
            break
        r = r * np.maximum(overshoot, 1.0) ** 2
    gain = np.zeros((robot.nu, 12 + model.internal))
    gain[:, design] = k
    return LQRGain(K=gain, P=p, design=design, eigenvalues=eigenvalues, r=r)


def _riccati(
    robot: Robot, model: HoverModel, design: np.ndarray, q: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, P, eigenvalues of A - B K) on the design states; ConfigError where there is no stabilising one."""
    a, b = model.A[np.ix_(design, design)], model.B[design]
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, np.diag(r))
    except (np.linalg.LinAlgError, ValueError) as error:
        raise ConfigError(
            f"no LQR for the {model.source} model of {robot.name}: (A, B) is not stabilisable on "
            f"{[STATE_NAMES[i] for i in design]} ({error})"
        ) from None
    k = np.linalg.solve(np.diag(r) + b.T @ p @ b, b.T @ p @ a)
    eigenvalues = np.linalg.eigvals(a - b @ k)
    if not np.all(np.isfinite(k)) or np.abs(eigenvalues).max() >= 1.0:
        raise ConfigError(
            f"the LQR for the {model.source} model of {robot.name} does not stabilise it "
            f"(closed-loop spectral radius {np.abs(eigenvalues).max():.4g})"
        )
    return k, p, eigenvalues


def terminal_matrix(robot: Robot, model: HoverModel, config: LQRConfig = LQRConfig()) -> np.ndarray:
    """(12, 12) the LQR's cost-to-go P on the design states of the 12-state (zeros elsewhere; a model's
    internal states left at hover): a terminal cost for MPC that makes a short horizon value what the
    state is worth after it."""
    gain = lqr_gain(robot, model, config)
    outer = gain.design < 12
    matrix = np.zeros((12, 12))
    matrix[np.ix_(gain.design[outer], gain.design[outer])] = 0.5 * (gain.P + gain.P.T)[np.ix_(outer, outer)]
    return matrix


class LQRController:
    """Hover at `target` with u = u* + du_ss - K (xi - xi_ss) (see the module docstring).

    `latencies_ms` holds each decision's wall time, as the MPC's does; `offset` is the current
    disturbance estimate (zero without `config.offset_window`); `internal` the model's internal states
    (motor activations, pending commands) as known from the commands sent.
    """

    def __init__(
        self,
        robot: Robot,
        model: HoverModel,
        target: np.ndarray | None = None,
        config: LQRConfig = LQRConfig(),
        observation_key: str | None = None,
    ):
        """`observation_key`: the 12-state it reads; None: the episode loop's "estimate" (what the robot's
        sensors give), or "state" in an observation without one. Raises ConfigError when the model
        admits no stabilising LQR."""
        self.robot, self.model, self.config, self.key = robot, model, config, observation_key
        self.target = robot.hover_position.copy() if target is None else np.asarray(target, float)
        self.gain = lqr_gain(robot, model, config)
        self._design = self.gain.design
        self._free = np.array([i for i in self._design if i not in _POSITION])  # xi_ss's unknowns
        self._steady = self._steady_state_map()
        self._estimate = OffsetEstimate(STATE_NAMES, config.offset_window) if config.offset_window else None
        self.reset()

    def reset(self) -> None:
        self._goal: np.ndarray | None = None  # (12,) a tracking reference's state now (`track`)
        self.latencies_ms: list[float] = []
        self._last: tuple[np.ndarray, float, np.ndarray] | None = None  # (z, heading, du) of the last step
        self.internal = np.zeros(self.model.internal)  # at hover, as an episode starts
        if self._estimate is not None:
            self._estimate.reset()

    @property
    def offset(self) -> np.ndarray:
        """(12,) the model's one-step bias as estimated so far (zeros for a plain LQR)."""
        return np.zeros(12) if self._estimate is None else self._estimate.value.copy()

    def error(self, state: np.ndarray, heading: float | None = None, follow: bool = True) -> np.ndarray:
        """xi: `state` relative to hover at the target, its position error in the frame of `heading`
        (default: the state's own yaw); while tracking, from the reference's position and (`follow`)
        its velocity and tilt."""
        heading = state[_YAW] if heading is None else heading
        xi = np.asarray(state, dtype=np.float64).copy()
        c, s = np.cos(heading), np.sin(heading)
        dx, dy, dz = xi[_POSITION] - (self.target if self._goal is None else self._goal[_POSITION])
        xi[_POSITION] = (c * dx + s * dy, -s * dx + c * dy, dz)
        if follow and self._goal is not None:  # tracking: velocity, roll and pitch from the reference's
            xi[_FOLLOWED] -= self._goal[_FOLLOWED]
        xi[_ANGLES] = wrap_angle(xi[_ANGLES])
        return xi

    def track(self, reference: np.ndarray | None, yaw: float) -> None:
        """Follow a tracking task's reference ((H + 1, 3) points, an observation's `reference`) from this
        step on: its position, its velocity (in the heading frame of `yaw`) and the roll and pitch its
        acceleration needs (the feedforward: on the reference the feedback is zero); None: the target."""
        if reference is None:
            self._goal = None
            return
        position, velocity, acceleration = feedforward(reference, self.robot.control_dt)
        c, s = np.cos(yaw), np.sin(yaw)
        goal = np.zeros(12)
        goal[_POSITION] = position
        goal[3:6] = (c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1], velocity[2])
        goal[6:8] = tilt_setpoints(acceleration, yaw, self.robot.gravity)
        self._goal = goal

    def steady_state(self, disturbance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z_ss (12 + internal,), du_ss (nu,)): where the model hovers under drift r + `disturbance`."""
        z = self._steady @ -self._pushed(disturbance)[self._design]
        steady = np.zeros(12 + self.model.internal)
        steady[self._free] = z[: self._free.size]
        return steady, z[self._free.size :]

    def _pushed(self, disturbance: np.ndarray) -> np.ndarray:
        """(12 + internal,) the model's drift plus a 12-state `disturbance`; internal states have none."""
        return np.r_[self.model.drift + disturbance, np.zeros(self.model.internal)]

    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        start = time.perf_counter()
        key = self.key or observation_key(observation, "estimate")
        state = np.asarray(observation[key], dtype=np.float64)
        if state.shape != (12,):
            raise ConfigError(f"the LQR needs the 12-state in {key!r}, got shape {state.shape}")
        if self._estimate is not None and self._last is not None:
            z_before, heading, du = self._last  # the step's error, both ends in the frame it started in
            predicted = self.model.A[:12] @ z_before + self.model.B[:12] @ du + self.model.drift
            self._estimate.update(self.error(state, heading, follow=False), predicted)
        self.track(observation.get(REFERENCE), float(state[_YAW]))
        action = self._feedback(np.r_[self.error(state), self.internal], *self.steady_state(self.offset))
        # the estimate's step measured from a fixed point (the reference's position then): the model's
        # linearisation is about rest, so a moving reference's velocity and tilt would read as a bias
        z, du = np.r_[self.error(state, follow=False), self.internal], action - self.model.action
        self._last = (z, float(state[_YAW]), du)
        self.internal = self.model.A[12:] @ z + self.model.B[12:] @ du  # the observer of what it sent
        self.latencies_ms.append(1e3 * (time.perf_counter() - start))
        return action

    def plan(self, state: np.ndarray, horizon: int) -> np.ndarray:
        """(horizon, nu) the thrusts this LQR would apply from `state` over the next steps, were its linear
        model exact: its closed loop rolled out in the frame of the state's heading. A guide for a
        sampling planner (`Planner.with_guide`): the hover linear feedback's plan as one candidate."""
        z = np.r_[self.error(np.asarray(state, dtype=np.float64)), self.internal]
        steady = self.steady_state(self.offset)
        disturbance = self._pushed(self.offset)
        actions = np.empty((horizon, self.robot.nu))
        for step in range(horizon):
            actions[step] = self._feedback(z, *steady)
            z = self.model.A @ z + self.model.B @ (actions[step] - self.model.action) + disturbance
        return actions

    def _feedback(self, z: np.ndarray, z_ss: np.ndarray, du_ss: np.ndarray) -> np.ndarray:
        """u* + du_ss - K (z - z_ss), angles wrapped; its wrench allocated inside the actuator range
        (the same thrusts where they fit; where they do not, the nearest wrench: robots.allocation)."""
        offset = z - z_ss
        offset[_ANGLES] = wrap_angle(offset[_ANGLES])
        action = self.model.action + du_ss - self.gain.K @ offset
        return self.robot.allocation.commands(self.robot.mixer @ action)

    def _steady_state_map(self) -> np.ndarray:
        """The least-(Q, R)-cost solution map of (A - I) xi + B du = -drift over the design rows."""
        design, size = self._design, 12 + self.model.internal
        q, r = np.r_[lqr_weights(self.robot, self.config)[0], np.zeros(self.model.internal)], self.gain.r
        scale = np.sqrt(np.concatenate([np.maximum(q[self._free], 1e-12 * q.max()), r]))
        m = np.concatenate(
            [(self.model.A - np.eye(size))[np.ix_(design, self._free)], self.model.B[design]], 1
        )
        return np.linalg.pinv(m / scale) / scale[:, None]
