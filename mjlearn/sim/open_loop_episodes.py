"""The fast path: open-loop exploration of many episodes at once through `mujoco.rollout`.

Open-loop controllers (random, uniform) do not look at observations, so whole episodes can be
stepped in C, one MjData per thread, instead of one control step at a time in the episode loop. The
result is the loop's dataset for the same initial states and actions: the task still places the
robot (`FlyerTask.place`), the states, the IMU readings (as dm_control's stepping leaves them: gyro
and framequat at the new state, the accelerometer from the last physics step's forward pass) and the
end of each episode (`termination_codes`, the task's own tilt / flight-box / divergence checks) are
taken from the rollout. MuJoCo resets diverged data inside a rollout; the fast path detects that
(the clock jumps back, or the state is not finite) and drops the control step where it happened,
as the loop does on a PhysicsError. Rewards are not computed here (records carry NaN).
Realistic robots behave as in the loop: lagging motors start at steady state, each episode flies its
own physics draw (one MjModel per episode), and with control latency L the action decided at step t acts
in step t + L (the hover thrust before the first decision lands).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control.rl import control
from mujoco import rollout as mj_rollout

from mjlearn.errors import ConfigError
from mjlearn.robots.state import qpos_qvel_from_state, state_from_qpos_qvel
from mjlearn.robots.variation import NOMINAL, PhysicsDraw
from mjlearn.sim.loop import EpisodeRecord, Observer
from mjlearn.sim.recorder import Recorder
from mjlearn.suite.flyer import TERMINATIONS, set_hover_activation, termination_codes

_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, act, ... (what rollout records)
_MAX_VALUE = 1e10  # MuJoCo's mjMAXVAL: larger qpos / qvel entries make mj_step reset the data


@dataclass(frozen=True)
class RolloutInputs:
    """One batch of E open-loop episodes as `mujoco.rollout` takes them, and what recording them needs."""

    models: mujoco.MjModel | list[mujoco.MjModel]  # the task's model, or one per episode (its draw)
    start_states: np.ndarray  # (E, nstate) full physics states after the episode start
    control_seq: np.ndarray  # (E, T n_sub + 1, nu) thrusts per physics step (+1: sensors at the end)
    decided: np.ndarray  # (E, T, nu) the actions decided, clipped (recorded)
    acting: np.ndarray  # (E, T, nu) the actions acting in each step (latency), before clipping
    applied: np.ndarray  # (E, T, nu) the same, clipped (applied)
    draws: list[PhysicsDraw]  # each episode's physics draw
    first: dict[str, np.ndarray]  # the first observations, each with a leading E axis


class OpenLoopRunner:
    """Runs batches of open-loop episodes of `env`'s task with `nthread` threads (default: all cores)."""

    def __init__(self, env: control.Environment, nthread: int | None = None):
        self.env = env
        self.physics, self.task = env.physics, env.task
        self.model = self.physics.model.ptr
        self.nthread = nthread or os.cpu_count() or 1
        self.datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self.n_sub = int(round(env.control_timestep() / self.physics.timestep()))
        self.nstate = mujoco.mj_stateSize(self.model, _SPEC)
        nq = self.model.nq
        self._qpos, self._qvel = slice(1, 1 + 7), slice(1 + nq, 1 + nq + 6)  # the free joint's, after time
        self._sensor = {name: self.model.sensor(name) for name in ("gyro", "accelerometer", "orientation")}

    @property
    def randomises(self) -> bool:
        """Whether each episode flies its own physics draw (one MjModel per episode)."""
        return self.task.variation is not None

    def start(
        self, initial_states: np.ndarray, models: list[mujoco.MjModel] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Place the robot at each (E, 12) initial state as an episode start does (dm_control's
        `reset_context`: reset, `FlyerTask.place`, forward with actuation off), in each episode's own
        model when given; return the (E, nstate) full physics states and the first observations
        (arrays with a leading E axis)."""
        data = self.datas[0]
        qpos, qvel = qpos_qvel_from_state(initial_states)
        starts = np.empty((len(initial_states), self.nstate))
        sensors = np.empty((len(initial_states), self.model.nsensordata))
        for e in range(len(initial_states)):
            model = self.model if models is None else models[e]
            flags = model.opt.disableflags
            model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_ACTUATION
            try:
                mujoco.mj_resetData(model, data)
                data.qpos[0:7], data.qvel[0:6], data.ctrl[:] = qpos[e], qvel[e], self.task.robot.hover_thrust
                set_hover_activation(model, data, self.task.robot)
                mujoco.mj_forward(model, data)
                mujoco.mj_getState(model, data, starts[e], _SPEC)
                sensors[e] = data.sensordata
            finally:
                model.opt.disableflags = flags
        first = {"state": state_from_qpos_qvel(starts[:, self._qpos], starts[:, self._qvel])}
        first |= {name: self._read(sensors, name) for name in self._sensor}
        return starts, first

    def inputs(
        self, initial_states: np.ndarray, actions: np.ndarray, physics: list[PhysicsDraw] | None = None
    ) -> RolloutInputs:
        """What `run` hands `mujoco.rollout` for these episodes (see `run`), and what it keeps to
        record them. Raises ConfigError for arrays of the wrong shapes."""
        initial_states, actions = np.asarray(initial_states, float), np.asarray(actions, float)
        n_ep, steps = actions.shape[:2]
        nu = self.task.robot.nu
        if initial_states.shape != (n_ep, 12) or actions.shape != (n_ep, steps, nu) or steps < 1:
            raise ConfigError(
                f"fast path needs (E, 12) initial states and (E, T >= 1, {nu}) actions, got "
                f"{initial_states.shape} and {actions.shape}"
            )
        robot = self.task.robot
        latency = robot.control_latency
        hover = np.broadcast_to(robot.hover_thrust, (n_ep, latency, nu))
        acting = np.concatenate([hover, actions[:, : steps - latency]], axis=1)[:, :steps]  # as requested
        applied = robot.clip(acting)
        draws = list(physics) if physics is not None else [NOMINAL] * n_ep
        models = self._models(draws) if self.randomises else None
        start_states, first = self.start(initial_states, models)
        control_seq = np.empty((n_ep, steps * self.n_sub + 1, nu))  # +1 step: sensors at the end
        control_seq[:, :-1].reshape(n_ep, steps, self.n_sub, nu)[:] = applied[:, :, None]
        control_seq[:, -1] = applied[:, -1]
        return RolloutInputs(
            models or self.model,
            start_states,
            control_seq,
            robot.clip(actions),
            acting,
            applied,
            draws,
            first,
        )

    def run(
        self,
        initial_states: np.ndarray,
        actions: np.ndarray,
        recorder: Recorder,
        *,
        observer: Observer | None = None,
        observer_seeds=None,
        physics: list[PhysicsDraw] | None = None,
    ) -> list[EpisodeRecord]:
        """Fly E episodes from (E, 12) `initial_states` under (E, T, nu) decided `actions`, adding them to
        `recorder`; `physics`: each episode's draw (`FlyerTask.draw_physics`) for a randomising robot."""
        batch = self.inputs(initial_states, actions, physics)
        n_ep, steps = batch.decided.shape[:2]
        with mj_rollout.Rollout(nthread=self.nthread) as runner:
            physics_states, sensordata = runner.rollout(
                batch.models, self.datas, batch.start_states, batch.control_seq
            )
        after = np.arange(1, steps + 1) * self.n_sub - 1  # rollout rows at the control-step boundaries
        boundary = physics_states[:, after]
        states = state_from_qpos_qvel(boundary[..., self._qpos], boundary[..., self._qvel])
        lengths, reasons, diverged = self._ends(
            states, batch.start_states, physics_states[:, : steps * self.n_sub]
        )
        whole = self._rows(batch, states, sensordata, after)
        clock = np.concatenate([batch.start_states[:, :1], boundary[..., 0]], axis=1)
        clipped_by = np.cumsum(np.any(batch.applied != batch.acting, axis=-1), axis=1)  # clipped up to a step
        records = []
        for e in range(n_ep):
            n = int(lengths[e])
            episode = {k: v[e, : n + 1] for k, v in whole.items()}
            seed = None if observer_seeds is None else observer_seeds[e]
            seen = _seen(episode, clock[e, : n + 1], observer, seed)
            tried = n + int(diverged[e])  # the loop clips (and counts) the action of a diverging step too
            record = EpisodeRecord(
                steps=n,
                seconds=n * self.env.control_timestep(),
                end_reason=str(reasons[e]),
                clipped_actions=int(clipped_by[e, tried - 1]) if tried else 0,
                total_reward=float("nan"),
                message="MuJoCo reset diverged physics inside the rollout" if diverged[e] else "",
            )
            draw = batch.draws[e] if self.randomises else None
            recorder.add_episode(episode["state"], seen, batch.decided[e, :n], record, draw)
            records.append(record)
        return records

    def _rows(
        self, batch: RolloutInputs, states: np.ndarray, sensordata: np.ndarray, after: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Each reading (and the state) of every episode from its first row on: (E, T + 1, ..) arrays,
        so an episode's rows are views of one array per reading, not a copy each. Read as dm_control's
        stepping leaves them (see the module docstring): gyro and framequat at the new state, the
        accelerometer from the last physics step's forward pass."""
        readings = {
            "gyro": self._read(sensordata[:, after + 1], "gyro"),
            "accelerometer": self._read(sensordata[:, after], "accelerometer"),
            "orientation": self._read(sensordata[:, after + 1], "orientation"),
            "state": states,
        }
        return {k: np.concatenate([batch.first[k][:, None], v], axis=1) for k, v in readings.items()}

    def _models(self, physics: list[PhysicsDraw]) -> list[mujoco.MjModel]:
        """One MjModel per episode, carrying that episode's physics draw."""
        models = []
        for draw in physics:
            model = copy.copy(self.model)
            self.task.variation.apply(model, draw)
            models.append(model)
        return models

    def _read(self, sensordata: np.ndarray, name: str) -> np.ndarray:
        sensor = self._sensor[name]
        return sensordata[..., sensor.adr[0] : sensor.adr[0] + sensor.dim[0]]

    def _ends(self, states: np.ndarray, start_states: np.ndarray, physics_states: np.ndarray):
        """Per episode: control steps kept, end reason, and whether the physics diverged."""
        n_ep, steps = states.shape[:2]
        dt = self.physics.timestep()
        expected = start_states[:, :1] + dt * np.arange(1, physics_states.shape[1] + 1)  # after each step
        clock_back = physics_states[..., 0] < expected - dt / 2  # MuJoCo reset the data in this step
        # a row holds a NaN or an infinity iff its sum is not finite: MuJoCo resets data whose positions
        # or velocities pass _MAX_VALUE and the rest (time, activations) stays small, so finite entries
        # cannot overflow the sum (one product: 5x cheaper than a pass of isfinite and all)
        with np.errstate(invalid="ignore", over="ignore"):  # inf - inf is the NaN looked for, not news
            sums = physics_states @ np.ones(physics_states.shape[-1])
        bad = clock_back | ~np.isfinite(sums)
        # a reset in the very first step leaves the clock right: catch it as MuJoCo's checks would
        start = np.concatenate([start_states[:, self._qpos], start_states[:, self._qvel]], axis=1)
        bad[:, 0] |= ~np.all(np.isfinite(start) & (np.abs(start) <= _MAX_VALUE), axis=1)
        first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), physics_states.shape[1])
        kept_before_divergence = first_bad // self.n_sub
        codes = termination_codes(states, self.task.robot, self.task.target)
        ended = codes > 0
        first_end = np.where(ended.any(axis=1), ended.argmax(axis=1) + 1, steps + 1)
        lengths = np.minimum(np.minimum(first_end, kept_before_divergence), steps)
        reasons = np.full(n_ep, "time_limit", dtype=object)
        by_task = first_end <= np.minimum(kept_before_divergence, steps)
        reasons[by_task] = [TERMINATIONS[codes[e, first_end[e] - 1] - 1] for e in np.flatnonzero(by_task)]
        diverged = ~by_task & (kept_before_divergence < steps)
        reasons[diverged] = "physics_divergence"
        return lengths, reasons, diverged


def _seen(episode: dict[str, np.ndarray], times: np.ndarray, observer: Observer | None, seed) -> np.ndarray:
    """What the sensors report of one episode: the state itself without an observer, else its
    measurements (the observer reset with the episode's seed first)."""
    if observer is None:
        return episode["state"]
    observer.reset(seed)
    return observer.measure(episode, times)
