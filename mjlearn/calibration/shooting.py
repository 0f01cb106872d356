"""Multi-step shooting through the MJCF: windows of k logged control steps, each started from a logged
observation and flown open loop on the logged commands with candidate robot parameters.

A window starts at a logged row: orientation from roll/pitch/yaw, body rates from the gyro less its
bias (or, for a log without a gyro, the Ionocraft's, from the attitude of the window's first row
and the RATE_ROWS rows before it: mjlearn.robots.attitude_rates, which the physics model's starts
share); position and linear velocity (unobserved) at the hover height and zero, which without drag
(density and viscosity 0) changes no predicted rate, attitude or specific force. The motors' state
(MuJoCo's filter activations) is not observed either: it follows from the commands, so it is
computed by running every episode's applied commands through the same first-order filter MuJoCo
integrates (Euler, one physics step at a time). Rows are integrated for their own duration (the
`dt` channel where the data has one). Readings follow the simulator's IMU (as mjlearn.models.physics):
gyro and orientation at the row's new state, the accelerometer in its last physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjlearn.data import Dataset
from mjlearn.data.lambert_sas import pwm_map, pwm_motor_order
from mjlearn.errors import ConfigError
from mjlearn.models.physics import CURVATURE, GYRO_OFFSET
from mjlearn.robots import Robot
from mjlearn.robots.attitude_rates import RATE_ROWS, attitude_rates, rate_weights
from mjlearn.robots.pwm import rotor_quadrants
from mjlearn.robots.state import qpos_qvel_from_state, quat_to_euler, wrap_angle

ANGLES = ("roll", "pitch", "yaw")  # what starts a window
GYRO = ("gx", "gy", "gz")  # the body rates a window starts from where the log has them
MIN_TAU_STEPS = 2.0  # the lag's lower bound in physics steps: MuJoCo's Euler filter is stable above 1
_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class Parameters:
    """Candidate robot parameters: what calibration identifies."""

    thrust_scale: tuple[float, ...]  # per actuator: delivered / nominal force per command
    curvature: float  # PWM map: the quadratic coefficient x (1 + curvature); 0 for data in newtons
    inertia_scale: tuple[float, float, float]  # per body axis: identified / nominal principal moment
    motor_tau: float  # s, first-order lag of every motor
    latency: int  # control steps from a logged command to the step it first acts in
    gyro_bias: tuple[float, float, float]  # rad/s, logged gyro minus the true body rate
    rate_damping: float = 0.0  # N m s/rad: the free joint's damping, -d w on the body rates (rotor drag)

    def __post_init__(self) -> None:
        if not (isinstance(self.latency, int) and self.latency >= 0):
            raise ConfigError(f"latency must be a whole number of control steps >= 0, got {self.latency!r}")
        if not self.motor_tau > 0:
            raise ConfigError(f"motor_tau must be > 0 s, got {self.motor_tau!r}")
        if not self.rate_damping >= 0:
            raise ConfigError(f"rate_damping must be >= 0 N m s/rad, got {self.rate_damping!r}")


def nominal(robot: Robot, latency: int = 0) -> Parameters:
    """The starting MJCF's own parameters (its motor lag, or one of a control step without one; its
    free joint's damping; a twin's PWM curvature and gyro offset)."""
    taus = robot.motor_tau[robot.motor_tau > 0]
    tau = float(taus.mean()) if taus.size else robot.control_dt
    model = robot.model()
    damping = float(model.dof_damping[free_dofs(model, model.body(robot.body).id)][-1])
    curvature = robot.params.get(CURVATURE, (0.0,))[0]
    offset = tuple(robot.params.get(GYRO_OFFSET, (0.0, 0.0, 0.0)))
    return Parameters(
        (1.0,) * len(robot.actuators), curvature, (1.0, 1.0, 1.0), tau, latency, offset, damping
    )


def free_dofs(model: mujoco.MjModel, body: int) -> slice:
    """The six degrees of freedom of the body's free joint (its damping acts on all six)."""
    start = int(model.body_dofadr[body])
    return slice(start, start + 6)


@dataclass(frozen=True)
class Windows:
    """Windows of `k` rows from a dataset's airborne rows (see the module docstring)."""

    start: np.ndarray  # (W,) global row index of each window's first row
    k: int


class Shooter:
    """Predicts windows of a dataset's rows under candidate `Parameters`."""

    def __init__(self, robot: Robot, data: Dataset, threads: int = 1):
        missing = [v for v in ANGLES if v not in data.variables]
        if missing:
            raise ConfigError(f"calibration starts each window from the attitude; the data lacks {missing}")
        self.robot, self.variables, self.threads = robot, tuple(data.variables), threads
        self.gyro = all(g in self.variables for g in GYRO)
        self.model = _filtered_model(robot)
        self._gear = self.model.actuator_gear.copy()
        self._body = self.model.body(robot.body).id
        self._inertia = self.model.body_inertia[self._body].copy()
        self.nominal_inertia = self._inertia.copy()  # principal moments of the starting MJCF
        self.h = float(self.model.opt.timestep)
        self.pwm = not data.meta.actions_in_newtons
        self._order = pwm_motor_order(robot.name, rotor_quadrants(self.model)) if self.pwm else None
        self._rows(data)
        self._sensor = {
            name: slice(self.model.sensor(name).adr[0], self.model.sensor(name).adr[0] + 3)
            for name in ("gyro", "accelerometer")
        }
        adr = self.model.sensor("orientation").adr[0]
        self._sensor["orientation"] = slice(adr, adr + 4)

    def _rows(self, data: Dataset) -> None:
        """Concatenate the episodes: observations, actions, per-row physics steps and flags."""
        obs, actions, steps, first, airborne, episode = [], [], [], [], [], []
        channels = tuple(data.meta.channels)
        for e in range(data.n_episodes):
            _, observations, acts = data.episode(e)
            n = acts.shape[0]
            extra = data.episode_channels(e)
            dt = extra[:n, channels.index("dt")] if "dt" in channels else np.full(n, data.meta.control_dt)
            up = extra[:n, channels.index("airborne")] if "airborne" in channels else np.ones(n)
            obs.append(observations[:n])
            actions.append(acts)
            steps.append(np.maximum(1, np.round(dt / self.h)).astype(int))
            first.append(np.arange(n) == 0)
            airborne.append(up > 0.5)
            episode.append(np.full(n, e))
            obs[-1] = np.concatenate([obs[-1], observations[n : n + 1]])  # the row after the last
        self.next_obs = np.concatenate([o[1:] for o in obs])
        self.obs = np.concatenate([o[:-1] for o in obs])
        self.actions = np.concatenate(actions).astype(np.float64)
        self.steps = np.concatenate(steps)
        self.first = np.concatenate(first)
        self.airborne = np.concatenate(airborne)
        self.episode = np.concatenate(episode)
        self.position = np.concatenate([np.arange(len(a)) for a in actions])  # rows since its episode began

    def windows(self, k: int, stride: int, warm: int = 4) -> Windows:
        """Windows of k airborne rows inside one episode, each `warm` rows or more after its start
        (so the motor filter and the latency have history; without a gyro, RATE_ROWS or more, for the
        body rates), every `stride` rows."""
        n, position = self.obs.shape[0], self.position
        warm = warm if self.gyro else max(warm, RATE_ROWS)
        ok = []
        for s in range(n - k + 1):
            rows = slice(s, s + k)
            if (
                position[s] >= warm
                and self.episode[s] == self.episode[s + k - 1]
                and self.airborne[rows].all()
            ):
                ok.append(s)
        chosen, last = [], -stride
        for s in ok:  # every stride-th acceptable start, counted within each run of starts
            if s - last >= stride:
                chosen.append(s)
                last = s
        return Windows(np.asarray(chosen, dtype=int), k)

    # -- commands and motors --------------------------------------------------------------------
    def commands(self, p: Parameters) -> np.ndarray:
        """(n, nu) commanded force per actuator (nominal N, before the thrust scale) acting in each row."""
        u = self.actions
        if self.pwm:
            thrust = np.empty_like(u)
            thrust[:, self._order] = pwm_map(self.robot.name).thrust_newtons(u, p.curvature)
        else:
            thrust = u
        lag = np.minimum(self.position, p.latency)  # an episode's first command holds until then
        return thrust[np.arange(len(u)) - lag]

    def activations(self, commands: np.ndarray, tau: float) -> np.ndarray:
        """(n, nu) each motor's filter state at the start of every row (the episode starts settled)."""
        decay = (1.0 - self.h / tau) ** self.steps
        act = np.empty_like(commands)
        for i in range(len(commands)):
            if self.first[i]:
                act[i] = commands[i]
            else:
                act[i] = commands[i - 1] + (act[i - 1] - commands[i - 1]) * decay[i - 1]
        return act

    def apply(self, p: Parameters) -> mujoco.MjModel:
        """The filtered model with `p`'s thrust scale, inertia, lag and rate damping."""
        model = self.model
        model.actuator_gear[:] = self._gear * np.asarray(p.thrust_scale)[:, None]
        model.body_inertia[self._body] = self._inertia * np.asarray(p.inertia_scale)
        model.actuator_dynprm[:, 0] = p.motor_tau
        model.dof_damping[free_dofs(model, self._body)] = p.rate_damping
        # a free body's mass matrix is precomputed (dof_M0): recompute it, on scratch data
        mujoco.mj_setConst(model, mujoco.MjData(model))
        return model

    # -- the simulation --------------------------------------------------------------------------
    def predict(self, p: Parameters, windows: Windows) -> np.ndarray:
        """(W, k, d) predicted observations of rows start+1 .. start+k of each window."""
        model = self.apply(p)
        commands = self.commands(p)
        act = self.activations(commands, p.motor_tau)
        rows = windows.start[:, None] + np.arange(windows.k)[None, :]  # (W, k)
        steps = self.steps[rows]
        ends = np.cumsum(steps, axis=1)  # physics steps through each row
        total = int(ends[:, -1].max()) + 1
        control = np.empty((len(rows), total, model.nu))
        for w in range(len(rows)):
            row_of_step = np.searchsorted(ends[w], np.arange(total), side="right")
            control[w] = commands[rows[w, np.minimum(row_of_step, windows.k - 1)]]
        start = self._start_states(model, windows.start, act[windows.start], p)
        _, sensordata = self._run(model, start, control)
        w_index = np.arange(len(rows))[:, None]
        at_end = sensordata[w_index, ends]  # (W, k, nsensor): computed at each row's new state
        last = sensordata[w_index, ends - 1]  # in each row's last physics step
        return self._observations(at_end, last, p)

    def _observations(self, at_end: np.ndarray, last: np.ndarray, p: Parameters) -> np.ndarray:
        gyro = at_end[..., self._sensor["gyro"]] + np.asarray(p.gyro_bias)
        euler = quat_to_euler(at_end[..., self._sensor["orientation"]])
        accel = last[..., self._sensor["accelerometer"]]
        values = {"gx": gyro[..., 0], "gy": gyro[..., 1], "gz": gyro[..., 2]}
        values.update({name: euler[..., i] for i, name in enumerate(ANGLES)})
        values.update({"ax": accel[..., 0], "ay": accel[..., 1], "az": accel[..., 2]})
        unknown = [v for v in self.variables if v not in values]
        if unknown:
            raise ConfigError(f"calibration predicts the IMU variables; {unknown} are not among them")
        return np.stack([values[v] for v in self.variables], axis=-1)

    def _start_states(self, model, starts: np.ndarray, act: np.ndarray, p: Parameters) -> np.ndarray:
        obs = self.obs[starts]
        state = np.zeros((len(obs), 12))
        state[:, 2] = self.robot.param("hover_height")
        state[:, 6:9] = obs[:, self.angle_columns()]
        if self.gyro:
            state[:, 9:12] = obs[:, [self.variables.index(g) for g in GYRO]] - np.asarray(p.gyro_bias)
        else:
            state[:, 9:12] = self.attitude_rates(starts)
        qpos, qvel = qpos_qvel_from_state(state)
        data = mujoco.MjData(model)
        template = np.empty(mujoco.mj_stateSize(model, _SPEC))
        mujoco.mj_getState(model, data, template, _SPEC)
        states = np.tile(template, (len(obs), 1))
        nq, nv = model.nq, model.nv
        states[:, 1 : 1 + nq] = qpos
        states[:, 1 + nq : 1 + nq + nv] = qvel
        states[:, 1 + nq + nv : 1 + nq + nv + model.na] = act
        return states

    def attitude_rates(self, starts: np.ndarray) -> np.ndarray:
        """(W, 3) body rates at rows `starts` read off the Euler angles of each and the RATE_ROWS rows
        before (same episode; mjlearn.robots.attitude_rates)."""
        durations = self.steps[starts[:, None] - np.arange(1, RATE_ROWS + 1)] * self.h
        back = self.obs[starts[:, None] - np.arange(RATE_ROWS + 1)][:, :, self.angle_columns()]
        return attitude_rates(back, durations)

    def angle_noise_gain(self) -> float:
        """What var(r_t) + cov(r_t, r_t+1) of an angle's one-step residuals is, per unit variance of
        its white measurement noise: 1 where the window starts from the gyro (r = n_t - n_t+1), more
        where the start rate comes from the noisy angles too (at the median step)."""
        c = np.array([-1.0, 1.0])  # the residual's coefficients on n_t+1, n_t, n_t-1, ...
        if not self.gyro:
            h = float(np.median(self.steps)) * self.h
            c = np.concatenate([c, np.zeros(RATE_ROWS)])
            c[1:] += h * rate_weights(np.full((1, RATE_ROWS), h))[0]
        return float(c @ c + c[:-1] @ c[1:])

    def _run(self, model, start: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        datas = [mujoco.MjData(model) for _ in range(self.threads)]
        with mj_rollout.Rollout(nthread=self.threads if self.threads > 1 else 0) as runner:
            return runner.rollout(model, datas, start, control)

    def truth(self, windows: Windows) -> np.ndarray:
        """(W, k, d) the logged observations the windows predict."""
        rows = windows.start[:, None] + np.arange(windows.k)[None, :]
        return self.next_obs[rows]

    def angle_columns(self) -> list[int]:
        return [self.variables.index(a) for a in ANGLES if a in self.variables]

    def difference(self, predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
        """predicted - true, angles wrapped."""
        error = predicted - true
        columns = self.angle_columns()
        error[..., columns] = wrap_angle(error[..., columns])
        return error


def _filtered_model(robot: Robot) -> mujoco.MjModel:
    """The robot's MjModel with first-order (filter) dynamics on every thrust actuator and no control
    clamp: identified scales apply beyond the nominal range as the real motors deliver them."""
    model = robot.model()
    if model.na != model.nu:
        spec = mujoco.MjSpec.from_file(str(robot.xml_path))
        for actuator in spec.actuators:
            actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTER
            actuator.dynprm[0] = max(robot.control_dt, MIN_TAU_STEPS * robot.physics_dt)
        for key in spec.keys:
            key.act = list(key.ctrl)
        model = spec.compile()
    model.actuator_ctrllimited[:] = 0
    return model
