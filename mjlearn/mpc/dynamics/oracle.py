"""The oracle: true MuJoCo dynamics behind the trajectory-dynamics interface, the upper bound.

Candidates are rolled out by `mujoco.rollout`, each action held for the control step's physics steps,
with one MjData per thread; the states after each control step are mapped back to the 12-state.
Planners on the oracle are the same planners, seeing only `trajectories`.

In a flight the oracle sees what the true robot is (`observe`, called by the controller with the rollout
loop's observation): it starts every rollout from the true MuJoCo state (`physics`: activations of lagging
motors included), flies the episode's own physics draw (`physics_params`: mass, inertia, each motor's
gain and time constant), and first applies the actions already on their way (`pending_actions`, the
robot's control latency), so a candidate's first action acts where it will on the robot. It stays the
upper bound of any comparison. Without an observation it starts from x0 (motors at hover, no latency).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from mjlearn.errors import ConfigError
from mjlearn.mpc.dynamics.base import Prediction, TrajectoryDynamics
from mjlearn.robots import Robot
from mjlearn.robots.state import STATE_NAMES, qpos_qvel_from_state, state_from_qpos_qvel
from mjlearn.robots.variation import PhysicsDraw, Variation, randomises
from mjlearn.suite.flyer import FULL_STATE, set_hover_activation

_SPEC = FULL_STATE


class OracleDynamics(TrajectoryDynamics):
    """Batched trajectory prediction on the robot's own compiled MJCF."""

    privileged = True  # it reads the true MuJoCo state and physics draw: no sensor gives them

    def __init__(self, robot: Robot, threads: int | None = None, physics_steps: int | None = None):
        """`threads`: MjData (and worker threads) for mujoco.rollout, in `data`; default: all cores.

        `physics_steps`: integration steps per control step; default the robot's own (exactly what the
        simulator does). Fewer, with a proportionally longer timestep, trade integration accuracy
        for speed (the Ionocraft's 10 physics steps per 1 ms control step make long horizons costly).
        """
        threads = threads or os.cpu_count() or 1
        if threads < 1:
            raise ConfigError(f"oracle threads must be >= 1, got {threads}")
        physics_steps = robot.n_substeps if physics_steps is None else physics_steps
        if not isinstance(physics_steps, int) or physics_steps < 1:
            raise ConfigError(f"oracle physics_steps must be an integer >= 1, got {physics_steps!r}")
        self.robot = robot
        self.variables = STATE_NAMES
        self.device = torch.device("cpu")
        self.model = robot.model()
        self.model.opt.timestep = robot.control_dt / physics_steps
        self.data = [mujoco.MjData(self.model) for _ in range(threads)]
        self._n_state = mujoco.mj_stateSize(self.model, _SPEC)
        self._substeps = physics_steps
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._variation = Variation(robot) if randomises(robot) else None
        self._params: np.ndarray | None = None  # the physics draw now in self.model
        self._start: np.ndarray | None = None  # the true MuJoCo state of the next decision
        self._pending = np.zeros((0, robot.nu))  # actions that act before a candidate's first

    def observe(self, observation: Mapping[str, np.ndarray]) -> None:
        """Take the true state, the episode's physics and the pending actions of this decision."""
        state = observation.get("physics")
        if state is not None:
            state = np.asarray(state, dtype=np.float64)
            if state.shape != (self._n_state,):
                raise ConfigError(
                    f"observation 'physics' has shape {state.shape}, expected ({self._n_state},): MuJoCo's "
                    f"full physics state of {self.robot.name}"
                )
        self._start = state
        params = observation.get("physics_params")
        if self._variation is not None and params is not None:
            params = np.asarray(params, dtype=np.float64)
            if self._params is None or not np.array_equal(params, self._params):
                self._variation.apply(self.model, PhysicsDraw.from_vector(params))
                self._params = params.copy()
        pending = observation.get("pending_actions")
        self._pending = (
            np.zeros((0, self.robot.nu))
            if pending is None
            else np.asarray(pending, np.float64).reshape(-1, self.robot.nu)
        )

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """MuJoCo's full physics state at the 12-state x0 (time 0, hover thrust as the last control,
        lagging motors at steady state)."""
        data = self.data[0]
        mujoco.mj_resetData(self.model, data)
        data.qpos[0:7], data.qvel[0:6] = qpos_qvel_from_state(x0)
        data.ctrl[:] = self.robot.hover_thrust
        set_hover_activation(self.model, data, self.robot)
        state = np.empty(self._n_state)
        mujoco.mj_getState(self.model, data, state, _SPEC)
        return state

    def trajectories(self, x0: torch.Tensor, actions: torch.Tensor) -> Prediction:
        n, horizon, _ = actions.shape
        ahead = self._pending.shape[0]
        candidates = actions.detach().cpu().numpy().astype(np.float64)
        if ahead:
            candidates = np.concatenate(
                [np.broadcast_to(self._pending, (n, ahead, self.robot.nu)), candidates], axis=1
            )
        controls = np.repeat(candidates, self._substeps, axis=1)
        key = (n, ahead + horizon)
        if key not in self._buffers:
            steps = key[1] * self._substeps
            self._buffers[key] = (
                np.empty((n, steps, self._n_state)),
                np.empty((n, steps, self.model.nsensordata)),
            )
        states, sensors = self._buffers[key]
        start = self._start if self._start is not None else self.initial_state(x0.detach().cpu().numpy())
        mj_rollout.rollout(
            self.model,
            self.data,
            start,
            controls,
            state=states,
            sensordata=sensors,
            persistent_pool=True,
        )
        ends = states[:, self._substeps - 1 :: self._substeps][:, ahead:]  # after each candidate action
        nq = self.model.nq
        x = state_from_qpos_qvel(ends[..., 1:8], ends[..., 1 + nq : 7 + nq])
        return Prediction(torch.from_numpy(x), 1, None)
