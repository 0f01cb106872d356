"""The `physics` model: each transition predicted by the robot's MJCF in MuJoCo, nothing learned.

From an observed row it sets the MuJoCo state, applies the row's action for the row's duration and
reads the next observation from the MJCF's own sensors, so its error on real data is the
simulator's: the sim-to-real gap, per variable.

- State: roll/pitch/yaw set the orientation, the gyro (gx gy gz, or the state's wx wy wz) the body
  rates. Where the observations hold no body rate (a log without a gyro, the Ionocraft's), the rates
  are read off the attitude of the row and the RATE_ROWS rows before it, as calibration's windows
  start (mjlearn.robots.attitude_rates: a least-squares parabola through the Euler angles), so the
  history window holds RATE_ROWS rows at least (a smaller `history` is raised to it; the window's
  rows are taken a control period apart, and an episode's first rows, whose window repeats its first
  row, read rates biased towards zero); in an open loop each row then starts from the rates the
  row before left the simulation with. What the observations do not hold is set, not guessed:
  position (x, y, z) defaults to the robot's hover height above the origin, in free air; linear
  velocity defaults to zero. With the MJCF's air density and viscosity at 0 (no aerodynamic drag)
  neither changes the predicted rates, attitude or specific force. Where the data has an `airborne` channel (a log's flight clock), rows
  with airborne = 0 start at rest on the MJCF's floor instead, level with the logged yaw and
  settled under the row's thrust (0.1 s: five contact time constants), so MuJoCo's contact holds
  the robot up as the ground held the real one while its motors spun up; their attitude changes by
  what the simulation turned it. The accelerometer is an output only: MuJoCo computes it.
- Actions: thrusts in newtons are applied as they are. A real log's PWM commands go through the
  robot's published PWM-to-thrust map (mjlearn.data.lambert_sas.AIRFRAMES: Förster 2015 for the Crazyflie 2.0),
  each logged motor driving the MJCF rotor at its position in the body frame.
- Duration: a row is integrated for its own logged duration (the data's `dt` channel, which the
  model takes whenever the data has it) in physics steps of the MJCF; otherwise for control_dt.
- Readings follow the simulator's IMU (mjlearn.sim.open_loop_episodes): gyro and orientation at the
  new state, the accelerometer from the last physics step.

`identify` (a model option, comma-separated) fits chosen gains by least squares, each the ratio of
the real change to the simulated change it scales, so each reads as "how wrong is the MJCF":
`thrust` (every rotor's thrust, from az), `roll_torque` and `pitch_torque` (the rotors' lever arms
about x and y, from gx and gy) and `yaw_torque` (the rotors' yaw reaction coefficient, from gz; a
negative gain means the MJCF's rotors spin the wrong way). Only the torque-to-inertia ratio is
observable, so a torque gain g equally means an inertia 1/g times the MJCF's. The thrust gain is
fitted first, then the three torque gains together. Actuator states, where an MJCF has them
(filter dynamics), are not observed by the log: a row's motors start at the thrust its history
window's commands leave them delivering (the oldest settled, each later one approached for a
control period; with history 1 the previous row's command, without a window the row's own), and
MuJoCo's filter is the motor lag. In an open-loop rollout (`open_loop`: evaluate's and
compare-models' k-step errors) each row's motors start where the row before left them, so a lagged
motor's state is carried through the window, not restarted at every row.

`robot=PATH` flies another MJCF of the data's airframe in place of the data's robot: a calibrated
twin (`mjlearn calibrate`), with its thrust, inertia, (filter) motor lag, rate damping (the free
joint's), gyro offset (`gyro_offset`: the reading less the body rate, taken off the logged gyro at
a row's start and added to the predicted one) and, for PWM data, its PWM map's curvature
(`pwm_curvature`).

`motor_tau` (s) adds what the ideal MJCF lacks, a first-order lag of each rotor's thrust: with a
history window (history >= 1) a row's thrust starts where the window leaves it and approaches
its own with that time constant (applied step by step as MuJoCo controls). `identify=...,motor_tau`
picks it from a grid (MOTOR_TAU_GRID) by the gyro and az error after fitting the gains at each value.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from mjlearn.data import Dataset
from mjlearn.data.lambert_sas import pwm_map, pwm_motor_order
from mjlearn.data.meta import NEWTONS
from mjlearn.errors import ConfigError
from mjlearn.models.base import DynamicsModel, ModelConfig, Transitions, register_model
from mjlearn.robots import Robot, load_robot
from mjlearn.robots.attitude_rates import RATE_ROWS, attitude_rates
from mjlearn.robots.pwm import airframe, rotor_quadrants
from mjlearn.robots.state import (
    IMU_NAMES,
    STATE_NAMES,
    qpos_qvel_from_state,
    quat_to_euler,
    quat_to_matrix,
    state_from_qpos_qvel,
    wrap_angle,
)

IDENTIFIABLE = ("thrust", "roll_torque", "pitch_torque", "yaw_torque")  # the gains
LAG = "motor_tau"
MOTOR_TAU_GRID = (0.0, 0.01, 0.02, 0.03, 0.045, 0.06, 0.08)  # seconds, the identified lag's choices
_TORQUES = IDENTIFIABLE[1:]
_TARGET = {"thrust": "az", "roll_torque": "gx", "pitch_torque": "gy", "yaw_torque": "gz"}
_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
DT_CHANNEL = "dt"
AIRBORNE_CHANNEL = "airborne"
CURVATURE = "pwm_curvature"  # a twin's PWM-map curvature (mjlearn.calibration.twin writes it)
GYRO_OFFSET = "gyro_offset"  # a twin's identified gyro offset, rad/s per axis (likewise)
RATES = ("gx", "gy", "gz", "wx", "wy", "wz")  # observations that hold the body rates
SETTLE_STEPS = 50  # physics steps a grounded row settles on the floor under its thrust (0.1 s at 2 ms)


@dataclass(frozen=True)
class PhysicsConfig(ModelConfig):
    """The physics model: what it identifies from the data (nothing by default). Of a history
    window it uses only the commands, for a motor lag (MuJoCo's state is the row's), and, where the
    observations hold no body rates, the angles they are read off."""

    identify: str = ""  # comma-separated: thrust, roll_torque, pitch_torque, yaw_torque, motor_tau
    motor_tau: float = 0.0  # s, rotor thrust lag (needs history >= 1 for the previous command); 0: none
    threads: int = 1  # MuJoCo rollout threads
    robot: str = ""  # MJCF file flown in place of the data's robot (a calibrated twin); "": the data's

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (isinstance(self.motor_tau, (int, float)) and 0 <= self.motor_tau < float("inf")):
            raise ConfigError(f"motor_tau must be a finite number of seconds >= 0, got {self.motor_tau!r}")
        if (self.motor_tau > 0 or LAG in self.parameters) and self.history < 1:
            raise ConfigError(
                "a motor lag needs each row's previous command: give the physics model history >= 1"
            )
        unknown = [p for p in self.parameters if p not in (*IDENTIFIABLE, LAG)]
        if unknown:
            raise ConfigError(
                f"identify names unknown parameter(s) {unknown}: expected some of {[*IDENTIFIABLE, LAG]}"
            )
        if not isinstance(self.threads, int) or self.threads < 1:
            raise ConfigError(f"threads must be a whole number >= 1, got {self.threads!r}")

    @property
    def parameters(self) -> tuple[str, ...]:
        return tuple(p.strip() for p in str(self.identify).split(",") if p.strip())


@register_model
class PhysicsModel(DynamicsModel):
    """One MuJoCo step of the MJCF per transition (see the module docstring)."""

    name = "physics"
    Config = PhysicsConfig
    seeded = False

    def _build(self) -> None:
        unknown = [v for v in self.variables if v not in IMU_NAMES and v not in STATE_NAMES]
        if unknown:
            raise ConfigError(
                f"the physics model predicts the 12-state and IMU variables; {unknown} are neither"
            )
        self.sim = self._load_sim()
        self.rates_from_attitude = not any(v in RATES for v in self.variables) and all(
            a in self.variables for a in ("roll", "pitch", "yaw")
        )
        if self.rates_from_attitude and self.config.history < RATE_ROWS:
            self.config = dataclasses.replace(self.config, history=RATE_ROWS)
        self.gains = {p: 1.0 for p in IDENTIFIABLE}  # identified scale factors (1: the MJCF as it is)
        self.motor_tau = float(self.config.motor_tau)
        self.control_dt = self.sim.control_dt
        model = self.sim.model()
        self._sensors = {
            name: slice(model.sensor(name).adr[0], model.sensor(name).adr[0] + model.sensor(name).dim[0])
            for name in ("gyro", "accelerometer", "orientation")
        }
        self._rotor_xy = rotor_quadrants(model)
        self._mjcf_lag = (
            model.na > 0
        )  # filter-type motors: the MJCF's own lag, started from the history window's commands
        if self._mjcf_lag and (self.config.motor_tau > 0 or LAG in self.config.parameters):
            raise ConfigError(
                f"{self.sim.name} has its own motor lag (filter actuators); motor_tau and identify=motor_tau "
                "add one to an MJCF without"
            )

    def _load_sim(self) -> Robot:
        """The MJCF flown: the data's robot, or the `robot` file of the same airframe (its twin).
        Raises RobotSpecError for a file that is not a robot, ConfigError for another airframe's."""
        if not self.config.robot:
            return load_robot(self.robot)
        sim = load_robot(self.config.robot)
        if airframe(sim.name) != airframe(self.robot):
            raise ConfigError(
                f"robot={self.config.robot} is a {airframe(sim.name)!r} MJCF; the data are of the {self.robot}"
            )
        return sim

    def fit(self, train: Dataset, validation: Dataset | None = None, progress: bool = False) -> dict:
        """Take the data's units, control period and (where it has them) the `dt` and `airborne`
        channels; fit the gains named in `identify`."""
        for channel in (DT_CHANNEL, AIRBORNE_CHANNEL):
            if channel in train.meta.channels and channel not in self.channels:
                self.channels = (*self.channels, channel)
        self.n_inputs = 4 + len(self.channels)
        self.control_dt = float(train.meta.control_dt or self.sim.control_dt)
        if not train.meta.actions_in_newtons:
            pwm_map(self.robot).thrust_newtons(0.0)  # refuses a robot without a published map
        return super().fit(train, validation, progress)

    def _fit(self, train: Transitions, validation: Transitions | None, progress: bool) -> dict:
        for parameter, target in _TARGET.items():
            if parameter in self.config.parameters and target not in self.variables:
                raise ConfigError(f"identifying {parameter} needs {target} among the observations")
        taus = MOTOR_TAU_GRID if LAG in self.config.parameters else (float(self.config.motor_tau),)
        fits = {}
        for tau in taus:
            self.motor_tau = tau
            fits[tau] = self._fit_gains(train)
        best = min(fits, key=lambda tau: fits[tau][1])
        self.motor_tau, self.gains = best, fits[best][0]
        identified = {p: self.gains[p] for p in IDENTIFIABLE if p in self.config.parameters}
        if LAG in self.config.parameters:
            identified[LAG] = best
        history: dict = {"n_train": int(train.x.shape[0]), "identified": identified}
        if self.rates_from_attitude:
            history["start_rates"] = f"from the attitude (history {self.history})"
        if len(taus) > 1:
            history["motor_tau_error"] = {str(tau): fits[tau][1] for tau in taus}
        return history

    def _fit_gains(self, train: Transitions) -> tuple[dict, float]:
        """The gains named in `identify` at the current motor lag, and the normalised error of the
        columns they were fitted on (gyro, az): ({gain: value}, error)."""
        self.gains = {p: 1.0 for p in IDENTIFIABLE}
        rates = self.start_rates(train.x, train.context)
        error = 0.0
        for group in (("thrust",), _TORQUES):
            chosen = [p for p in group if p in self.config.parameters]
            if not chosen:
                continue
            nominal = self._simulate(train.x, train.u, self._window_thrust(train.context), rates)[0]
            for p in chosen:
                self.gains[p] = 0.0
            without = self._simulate(train.x, train.u, self._window_thrust(train.context), rates)[0]
            for p in chosen:
                column = self.variables.index(_TARGET[p])
                scaled = nominal[:, column] - without[:, column]  # the change the gain scales, at gain 1
                real = train.x[:, column] + train.dx[:, column] - without[:, column]
                self.gains[p] = float(scaled @ real / max(scaled @ scaled, 1e-300))
                residual = real - self.gains[p] * scaled
                error += float(residual @ residual) / max(
                    float(train.dx[:, column].var()) * len(real), 1e-300
                )
        return dict(self.gains), error

    def _lags(self) -> bool:
        return self.motor_tau > 0 or self._mjcf_lag

    def _window_thrust(self, context) -> np.ndarray | None:
        """(n, 4) the thrust each motor delivers as a row starts, from its history window's commands:
        the oldest settled, each later one approached with the motor lag for a control period (with
        history 1, the previous row's command); None without a lag or a window."""
        if self.history < 1 or context is None or not self._lags():
            return None
        context = _numpy(context)
        d = len(self.variables)
        commands = self.thrusts(context[:, :, d : d + 4].reshape(-1, 4).astype(np.float64))
        commands = commands.reshape(context.shape[0], context.shape[1], 4)
        delivered = commands[:, 0]
        remaining = self._remaining(self.control_dt)
        for j in range(1, commands.shape[1]):
            delivered = commands[:, j] + (delivered - commands[:, j]) * remaining
        return delivered

    def start_rates(self, x, context) -> np.ndarray | None:
        """(n, 3) body rates at the rows' start read off the attitude of each row and the RATE_ROWS
        rows of its window before it, a control period apart; None where the observations hold them."""
        if not self.rates_from_attitude:
            return None
        columns = [self.variables.index(a) for a in ("roll", "pitch", "yaw")]
        now = _numpy(x)[:, None, columns]
        before = _numpy(context)[:, ::-1][:, :RATE_ROWS, columns]  # newest first
        durations = np.full((now.shape[0], RATE_ROWS), self.control_dt)
        return attitude_rates(np.concatenate([now, before], axis=1), durations)

    def _remaining(self, seconds) -> np.ndarray:
        """The share of a step change of command a motor has still to make after `seconds` (per
        actuator; MuJoCo's filter integrated by Euler steps, an added lag exactly)."""
        h = self._mj_model().opt.timestep
        steps = np.round(np.asarray(seconds, dtype=float) / h)[..., None]
        if self._mjcf_lag:
            tau = self._mj_model().actuator_dynprm[:, 0]
            return np.where(tau > 0, 1.0 - h / np.where(tau > 0, tau, 1.0), 0.0) ** steps
        return np.exp(-steps * h / self.motor_tau)

    def _delta(
        self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None, context=None
    ) -> torch.Tensor:
        return self._carried_delta(x, u, member, context, None)[0]

    def _carried_delta(self, x, u, member, context, carry):
        """One row's change, the motors starting at the thrust the row before left them delivering
        and, where the observations hold no body rates, the body at the rates it left it with
        (`carry`; at an open loop's first row, both from the history window): (change, (thrust
        delivered, body rates) at the row's end)."""
        x_np = x.detach().cpu().numpy().astype(np.float64)
        inputs = u.detach().cpu().numpy().astype(np.float64)
        if carry is None:
            carry = (self._window_thrust(context), self.start_rates(x_np, context))
        predicted, delivered, rates = self._simulate(x_np, inputs, *carry)
        delta = predicted - x_np
        delta[:, self.angles] = wrap_angle(delta[:, self.angles])
        carried = (delivered, rates if self.rates_from_attitude else None)
        return torch.as_tensor(delta, dtype=x.dtype, device=x.device), carried

    # -- the simulation --------------------------------------------------------------------------
    def _simulate(
        self,
        x: np.ndarray,
        inputs: np.ndarray,
        delivered: np.ndarray | None = None,
        rates: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, d) observations and (n, 4 + k) inputs -> (n, d) observations one row later, (n, 4)
        the thrust each motor delivers at its end and (n, 3) the body rates there; `delivered` (n, 4):
        what the motors deliver as the row starts, where a motor lag starts from it (None: the row's
        own command); `rates` (n, 3): the body rates it starts at where `x` holds none (None: zero)."""
        model = self._mj_model()
        n = x.shape[0]
        thrust = self.thrusts(inputs[:, :4])
        if n == 0:
            return x.copy(), thrust, np.zeros((0, 3))
        duration = self._channel(inputs, DT_CHANNEL, self.control_dt)
        steps = np.maximum(1, np.round(duration / model.opt.timestep)).astype(int)
        grounded = self._channel(inputs, AIRBORNE_CHANNEL, 1.0) < 0.5
        before_thrust = thrust if delivered is None else delivered
        start = self._initial_states(model, x, before_thrust if self._mjcf_lag else thrust, grounded, rates)
        if grounded.any():
            settle = np.repeat(thrust[grounded, None, :], SETTLE_STEPS, axis=1)
            start[grounded] = self._run(model, start[grounded], settle)[0][:, -1]
            start[grounded, 0] = 0.0  # the clock restarts after settling
        end = np.empty_like(start)
        readings = np.empty((n, 2, model.nsensordata))  # in the last step, and at the new state (+1 step)
        for count in np.unique(steps):  # rows of one duration together: none runs longer than it needs
            batch = np.flatnonzero(steps == count)
            control = self._lagged(before_thrust[batch], thrust[batch], int(count) + 1, model.opt.timestep)
            states, sensordata = self._run(model, start[batch], control)
            end[batch] = states[:, count - 1]
            readings[batch] = sensordata[:, count - 1 : count + 1]
        nq = model.nq
        rates_end = state_from_qpos_qvel(end[:, 1 : 1 + 7], end[:, 1 + nq : 1 + nq + 6])[:, 9:12]
        delivered_end = self._delivered(thrust, before_thrust, end, steps)
        return self._observe(x, start, end, readings), delivered_end, rates_end

    def _delivered(self, thrust, before, end: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """(n, 4) the thrust delivered at the rows' ends: the MJCF filter's activations, an added lag's
        value after the rows' physics steps, or the command itself without a lag."""
        model = self._mj_model()
        if self._mjcf_lag:
            state = 1 + model.nq + model.nv
            delivered = thrust.copy()
            delivered[:, model.actuator_actadr >= 0] = end[:, state : state + model.na]
            return delivered
        if self.motor_tau > 0:
            return thrust + (before - thrust) * self._remaining(steps * model.opt.timestep)
        return thrust

    def _observe(self, x: np.ndarray, start: np.ndarray, end: np.ndarray, readings: np.ndarray) -> np.ndarray:
        """The observations after the rows, from their start and end states and their sensor readings."""
        model = self._mj_model()
        nq = model.nq
        before = state_from_qpos_qvel(start[:, 1 : 1 + 7], start[:, 1 + nq : 1 + nq + 6])
        after = state_from_qpos_qvel(end[:, 1 : 1 + 7], end[:, 1 + nq : 1 + nq + 6])
        gyro = self._read(readings[:, 1], "gyro") + self._gyro_offset()
        accelerometer = self._read(readings[:, 0], "accelerometer")
        turned = wrap_angle(quat_to_euler(self._read(readings[:, 1], "orientation")) - before[:, 6:9])
        values = dict(zip(STATE_NAMES, after.T))
        values.update({f"g{axis}": gyro[:, i] for i, axis in enumerate("xyz")})
        values.update({f"a{axis}": accelerometer[:, i] for i, axis in enumerate("xyz")})
        moved = dict(zip(STATE_NAMES[0:3], (after[:, 0:3] - before[:, 0:3]).T))
        moved.update(zip(("roll", "pitch", "yaw"), turned.T))
        # Position and attitude move by what the simulation moved them: a grounded row starts level
        # on the floor, whatever tilt the log's estimator reported there.
        return np.stack(
            [x[:, i] + moved[v] if v in moved else values[v] for i, v in enumerate(self.variables)], axis=1
        )

    def _gyro_offset(self) -> np.ndarray:
        """(3,) rad/s a calibrated twin's gyro reads above the body rate (0 for other MJCFs)."""
        return np.asarray(self.sim.params.get(GYRO_OFFSET, (0.0, 0.0, 0.0)), dtype=float)

    def _channel(self, inputs: np.ndarray, channel: str, default: float) -> np.ndarray:
        if channel not in self.channels:
            return np.full(inputs.shape[0], default)
        return inputs[:, 4 + self.channels.index(channel)]

    def _lagged(self, before: np.ndarray, after: np.ndarray, steps: int, h: float) -> np.ndarray:
        """(n, steps, 4) thrusts per physics step: from `before` towards `after` with the motor lag
        (at each step's midpoint), or `after` throughout without one."""
        if self.motor_tau <= 0 or self._mjcf_lag:  # the MJCF's filter lags from the state's activations
            return np.repeat(after[:, None, :], steps, axis=1)
        remaining = np.exp(-(np.arange(steps) + 0.5) * h / self.motor_tau)[None, :, None]
        return after[:, None, :] + (before - after)[:, None, :] * remaining

    def _run(self, model, start: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States and sensor readings after each physics step under (n, steps, nu) controls."""
        if self.config.threads == 1:
            return mj_rollout.rollout(model, mujoco.MjData(model), start, control)
        datas = [mujoco.MjData(model) for _ in range(self.config.threads)]
        with mj_rollout.Rollout(nthread=self.config.threads) as runner:
            return runner.rollout(model, datas, start, control)

    def thrusts(self, actions: np.ndarray) -> np.ndarray:
        """(n, 4) actions in the training data's unit -> (n, 4) thrusts (N) on the MJCF's actuators,
        with the identified thrust gain."""
        actions = np.asarray(actions, dtype=np.float64)
        if self.action_unit == NEWTONS:
            thrust = actions
        else:
            thrust = np.empty_like(actions)
            curvature = self.sim.params.get(CURVATURE, (0.0,))[0]  # a calibrated twin's
            thrust[:, self._motor_order()] = pwm_map(self.robot).thrust_newtons(actions, curvature)
        return thrust * self.gains["thrust"]

    def _motor_order(self) -> list[int]:
        return pwm_motor_order(self.robot, self._rotor_xy)

    def _mj_model(self) -> mujoco.MjModel:
        """The robot's MjModel with the identified torque gains applied."""
        return _scaled_model(self.sim, tuple(self.gains[p] for p in IDENTIFIABLE[1:]))

    def _initial_states(
        self,
        model: mujoco.MjModel,
        x: np.ndarray,
        thrust: np.ndarray,
        grounded: np.ndarray,
        rates: np.ndarray | None = None,
    ) -> np.ndarray:
        """(n, nstate) full physics states with what `x` observes set and the rest at its defaults
        (the body rates at `rates` where given); `grounded` rows rest on the floor."""
        n = x.shape[0]
        state = np.zeros((n, 12))
        state[:, 2] = self.sim.param("hover_height")
        if rates is not None:
            state[:, 9:12] = rates
        for i, name in enumerate(self.variables):
            if name in STATE_NAMES:
                state[:, STATE_NAMES.index(name)] = x[:, i]
            elif name in ("gx", "gy", "gz"):  # the body rate: the reading less the twin's gyro offset
                state[:, 9 + "xyz".index(name[1])] = x[:, i] - self._gyro_offset()["xyz".index(name[1])]
        state[grounded, 0:2] = 0.0
        state[grounded, 3:8] = 0.0  # at rest and level (the yaw is kept)
        state[grounded, 9:12] = 0.0
        qpos, qvel = qpos_qvel_from_state(state)
        if grounded.any():
            qpos[grounded, 2] = self._resting_height(model, qpos[grounded, 3:7])
        data = mujoco.MjData(model)
        mujoco.mj_resetData(model, data)
        template = np.empty(mujoco.mj_stateSize(model, _SPEC))
        mujoco.mj_getState(model, data, template, _SPEC)
        states = np.tile(template, (n, 1))
        nq, nv = model.nq, model.nv
        states[:, 1 : 1 + 7] = qpos
        states[:, 1 + nq : 1 + nq + 6] = qvel
        if model.na:  # filter-type thrust actuators: their state is the thrust they deliver
            states[:, 1 + nq + nv : 1 + nq + nv + model.na] = thrust[:, model.actuator_actadr >= 0]
        return states

    def _resting_height(self, model: mujoco.MjModel, quat: np.ndarray) -> np.ndarray:
        """(n,) heights of the free body at which its lowest collision-geom corner touches z = 0."""
        body = model.body(self.sim.body).id
        corners = []
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)
        for g in np.flatnonzero(
            (model.geom_bodyid == body) & ((model.geom_contype | model.geom_conaffinity) > 0)
        ):
            local = model.geom_aabb[g, :3] + signs * model.geom_aabb[g, 3:]  # (8, 3) in the geom frame
            rotation = quat_to_matrix(model.geom_quat[g])
            corners.append(local @ rotation.T + model.geom_pos[g])  # in the body frame
        if not corners:
            raise ConfigError(f"the {self.robot} has no collision geom to rest on the floor with")
        points = np.concatenate(corners)  # (m, 3)
        lowest = np.einsum("nij,mj->nmi", quat_to_matrix(quat), points)[..., 2].min(axis=1)
        return -lowest

    def _read(self, sensordata: np.ndarray, name: str) -> np.ndarray:
        return sensordata[:, self._sensors[name]]

    # -- files -----------------------------------------------------------------------------------
    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        return {"gains": dict(self.gains), "motor_tau": self.motor_tau, "control_dt": self.control_dt}, {}

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        self.gains = {p: float(stats["gains"][p]) for p in IDENTIFIABLE}
        self.motor_tau = float(stats["motor_tau"])
        self.control_dt = float(stats["control_dt"])


def _numpy(values) -> np.ndarray:
    """A tensor or array as a float64 numpy array."""
    if isinstance(values, torch.Tensor):
        values = values.detach().cpu().numpy()
    return np.asarray(values, dtype=np.float64)


@functools.cache
def _scaled_model(robot: Robot, torque_gains: tuple[float, float, float]) -> mujoco.MjModel:
    """The robot's MjModel with rotor lever arms scaled by the roll and pitch gains (site y and x)
    and the yaw reaction coefficients (gear[5]) by the yaw gain."""
    model = robot.model()
    roll, pitch, yaw = torque_gains
    for i in range(model.nu):
        model.site_pos[model.actuator_trnid[i, 0], :2] *= (pitch, roll)  # x arm -> pitch, y arm -> roll
        model.actuator_gear[i, 5] *= yaw
    return model
