"""Per-episode physical variation: the robot's mass, inertia, each motor's thrust gain and time constant.

A robot file gives relative ranges (`mass_range`, `inertia_range`, `thrust_gain_range`,
`motor_tau_range` in `<custom>`); the task draws one `PhysicsDraw` per episode from the episode's seed
(`draw_physics`) and `Variation.apply` writes it into the episode's MjModel, always from the file's own
nominal values. The draw is recorded with the episode (dataset metadata, flight.npz) and travels in the
observation (`PhysicsDraw.vector`), so the oracle can fly the very physics of the episode.
Mass and inertia scale every body of the robot; the mixer, hover thrust and mass the rest of mjlearn
uses stay those of the file (what a user knows of the nominal robot).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjlearn.robots.params import RANGE_KEYS
from mjlearn.robots.robot import Robot

N_MOTORS = 4  # of the nominal draw; a randomising robot's draws have one factor per actuator (nu)


@dataclass(frozen=True)
class PhysicsDraw:
    """Factors (relative to the robot file) of one episode's physics."""

    mass: float = 1.0  # x every body's mass
    inertia: float = 1.0  # x every body's principal moments (one factor: the body stays physical)
    thrust_gain: tuple[float, ...] = (1.0,) * N_MOTORS  # x each motor's force per commanded newton
    motor_tau: tuple[float, ...] = (1.0,) * N_MOTORS  # x each motor's time constant (dynprm)

    def vector(self) -> np.ndarray:
        """(2 + 2 nu,) [mass, inertia, nu thrust gains, nu time constants]: the observation's
        `physics_params`."""
        return np.array([self.mass, self.inertia, *self.thrust_gain, *self.motor_tau])

    @classmethod
    def from_vector(cls, values: np.ndarray) -> PhysicsDraw:
        values = [float(v) for v in np.asarray(values, dtype=float)]
        n = (len(values) - 2) // 2  # motors
        return cls(values[0], values[1], tuple(values[2 : 2 + n]), tuple(values[2 + n : 2 + 2 * n]))

    def to_json(self) -> dict:
        """As recorded per episode in dataset metadata."""
        return {
            "mass": self.mass,
            "inertia": self.inertia,
            "thrust_gain": list(self.thrust_gain),
            "motor_tau": list(self.motor_tau),
        }


NOMINAL = PhysicsDraw()


def randomises(robot: Robot) -> bool:
    """Whether the robot's file gives any non-zero randomisation range."""
    return any(any(v != 0.0 for v in robot.params[k]) for k in RANGE_KEYS)


def draw_physics(robot: Robot, rng: np.random.RandomState) -> PhysicsDraw:
    """One episode's factors, 1 + U(min, max) per quantity (per motor for gains and time constants).

    Draws nothing (and leaves `rng` untouched) for a robot without randomisation.
    """
    if not randomises(robot):
        return NOMINAL

    def factor(key: str, n: int | None = None) -> np.ndarray:
        low, high = robot.params[key]
        return 1.0 + rng.uniform(low, high, n)

    return PhysicsDraw(
        mass=float(factor("mass_range")),
        inertia=float(factor("inertia_range")),
        thrust_gain=tuple(float(v) for v in factor("thrust_gain_range", robot.nu)),
        motor_tau=tuple(float(v) for v in factor("motor_tau_range", robot.nu)),
    )


class Variation:
    """Writes draws into MjModels of one robot, from the nominal values of its file."""

    def __init__(self, robot: Robot):
        model = robot.model()
        root = model.body(robot.body).id
        self.bodies = np.array([b for b in range(model.nbody) if _in_subtree(model, b, root)])
        self.actuators = np.array([model.actuator(name).id for name in robot.actuators])
        self.mass = model.body_mass[self.bodies].copy()
        self.inertia = model.body_inertia[self.bodies].copy()
        self.gain = model.actuator_gainprm[self.actuators, 0].copy()
        self.tau = model.actuator_dynprm[self.actuators, 0].copy()

    def apply(self, model: mujoco.MjModel, draw: PhysicsDraw) -> None:
        """Set `model`'s masses, inertias, gains and time constants to nominal x the draw's factors."""
        model.body_mass[self.bodies] = self.mass * draw.mass
        model.body_inertia[self.bodies] = self.inertia * draw.inertia
        model.actuator_gainprm[self.actuators, 0] = self.gain * np.asarray(draw.thrust_gain)
        model.actuator_dynprm[self.actuators, 0] = self.tau * np.asarray(draw.motor_tau)
        # MuJoCo keeps constants derived from masses (the mass matrix of simple bodies, subtree masses):
        # recompute them, on scratch data (mj_setConst overwrites the state of the data it is given)
        mujoco.mj_setConst(model, mujoco.MjData(model))


def _in_subtree(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return body == root
