"""What a realistic robot's gymnasium observation holds: its sensors' readings, not the simulator's truth.

Each observation entry is read through `mjlearn.sim.sensors.ObservationModel.for_robot`, the sensor model
that `mjlearn collect` and `mjlearn run` record and learn on: `state` through the `full` set (motion
capture's position, velocity and attitude noise, the attitude filter's error on roll, pitch and yaw, the
gyro's rates), `gyro` and `accelerometer` through the IMU's variables (noise, a bias drawn per episode,
the IMU rate with a hold), `orientation` through the IMU's attitude (its noise through the attitude
filter), as the quaternion (w, x, y, z) of the filtered roll, pitch and yaw. The privileged entries
(`physics`, `physics_params`) are no sensor: they stay the simulator's, for an oracle that names them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mjlearn.robots import Robot
from mjlearn.robots.state import euler_to_quat
from mjlearn.sim.sensors import ObservationModel

SENSOR_SETS = {  # observation entry -> the observation set (mjlearn.sim.sensors) that reads it
    "state": "full",
    "gyro": "gx,gy,gz",
    "accelerometer": "ax,ay,az",
    "orientation": "roll,pitch,yaw",
}


class Sensors:
    """The sensor models of a robot's observation entries `keys` (see the module docstring)."""

    def __init__(self, robot: Robot, keys: Sequence[str]):
        self.models = {
            key: ObservationModel.for_robot(robot, SENSOR_SETS[key]) for key in keys if key in SENSOR_SETS
        }

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode's sensor streams (biases, noise, hold, filter), seeded from `rng`."""
        for model, seed in zip(self.models.values(), rng.integers(0, 2**63, size=len(self.models))):
            model.reset(int(seed))

    def __call__(self, observation: Mapping[str, np.ndarray], time: float) -> dict[str, np.ndarray]:
        """The task's `observation` with each sensed entry replaced by its reading at `time` (seconds)."""
        read = dict(observation)
        for key, model in self.models.items():
            value = model(observation, time)
            read[key] = euler_to_quat(value) if key == "orientation" else value
        return read


__all__ = ["SENSOR_SETS", "Sensors"]
