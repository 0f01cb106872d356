"""The `residual` model: the physics model's prediction plus a learned correction (hybrid model).

The correction is an MLP or a PETS ensemble (`learner`) trained on what the physics model gets
wrong, x_{t+1} - x_t - f_physics(x_t, u_t). It sees what the other networks see (eq. 15's inputs,
the channels, a history window with `history=K`) and, with `physics_input`, the physics model's
predicted change as well, so it can
rescale a simulated effect instead of re-learning it. The physics model's gains are fitted first
(`identify`: all four by default, the MJCF's torques being far off on the real Crazyflie,
docs/real-data.md; add `motor_tau` with history >= 1 for the motor lag); see mjlearn.models.physics
for what it sets, integrates and assumes. Where the observations hold no body rates, the physics
model reads them off the angles of a history window of RATE_ROWS rows at least, and the residual's
history (the correction's too) is raised with it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Literal

import torch

from mjlearn.data import Dataset
from mjlearn.errors import ConfigError
from mjlearn.models.base import DynamicsModel, Transitions, register_model
from mjlearn.models.ensemble import EnsembleConfig, EnsembleModel
from mjlearn.models.mlp import MLPModel
from mjlearn.models.physics import PhysicsConfig, PhysicsModel
from mjlearn.models.training import NetworkConfig

LEARNERS = {"mlp": MLPModel, "ensemble": EnsembleModel}
PHYSICS_PREFIX = "physics:"  # the correction network's inputs holding the physics model's change


@dataclass(frozen=True)
class ResidualConfig(EnsembleConfig):
    """The correction network (an MLP or an ensemble), and the physics model it corrects."""

    learner: Literal["mlp", "ensemble"] = "ensemble"  # the correction: mlp or ensemble
    physics_input: bool = True  # feed the physics model's predicted change to the correction
    identify: str = "thrust,roll_torque,pitch_torque,yaw_torque"  # physics fitted first ("": nothing)
    robot: str = ""  # MJCF file the physics flies in place of the data's robot (a twin); "": the data's

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner not in LEARNERS:
            raise ConfigError(f"learner must be one of {', '.join(LEARNERS)}, got {self.learner!r}")
        self.physics_config()  # validates the names

    def physics_config(self) -> PhysicsConfig:
        return PhysicsConfig(
            identify=self.identify, history=self.history, action_delay=self.action_delay, robot=self.robot
        )

    def learner_config(self) -> NetworkConfig:
        cls = LEARNERS[self.learner].Config
        return cls(**{f.name: getattr(self, f.name) for f in fields(cls)})


@register_model
class ResidualModel(DynamicsModel):
    """Physics prediction + learned correction; variance and members are the correction's."""

    name = "residual"
    Config = ResidualConfig

    @property
    def n_members(self) -> int:  # type: ignore[override]
        return self.correction.n_members

    @property
    def has_variance(self) -> bool:  # type: ignore[override]
        return self.config.learner == "ensemble"

    def _build(self) -> None:
        self.physics = PhysicsModel(
            self.robot, self.variables, self.config.physics_config(), self.seed, "cpu"
        )
        if self.physics.history > self.history:  # it reads body rates off the window's angles
            self.config = replace(self.config, history=self.physics.history)
        self.correction = self._make_correction()

    def _make_correction(self) -> DynamicsModel:
        physics = [f"{PHYSICS_PREFIX}{v}" for v in self.variables] if self.config.physics_input else []
        return LEARNERS[self.config.learner](
            self.robot,
            self.variables,
            self.config.learner_config(),
            seed=self.seed,
            device=str(self.device),
            channels=(*self.channels, *physics),
        )

    def fit(self, train: Dataset, validation: Dataset | None = None, progress: bool = False) -> dict:
        """Fit the physics gains, then the correction on what physics leaves unexplained."""
        physics_history = self.physics.fit(train)
        self.channels = tuple(dict.fromkeys((*self.channels, *self.physics.channels)))
        self.n_inputs = 4 + len(self.channels)
        self.correction = self._make_correction()
        history = super().fit(train, validation, progress)
        return {"physics": physics_history, **history}

    def _fit(self, train: Transitions, validation: Transitions | None, progress: bool) -> dict:
        history = self.correction._fit(
            self._residuals(train), None if validation is None else self._residuals(validation), progress
        )
        self.correction.fitted = True
        return history

    def _residuals(self, data: Transitions) -> Transitions:
        """The correction's training transitions: its inputs, and the change physics does not predict."""
        x, u = torch.as_tensor(data.x), torch.as_tensor(data.u)
        physics = self._physics_delta(x, u, torch.as_tensor(data.context))[0]
        return Transitions(
            x=data.x,
            u=self._correction_inputs(u, physics).numpy(),
            dx=data.dx - physics.numpy(),
            context=data.context,
        )

    def _physics_delta(
        self, x: torch.Tensor, u: torch.Tensor, context: torch.Tensor, carry=None
    ) -> tuple[torch.Tensor, object]:
        """The physics model's change, and the motor thrust it hands the next row of an open loop."""
        columns = [0, 1, 2, 3, *(4 + self.channels.index(c) for c in self.physics.channels)]
        return self.physics._carried_delta(x.double(), u.double()[:, columns], None, context, carry)

    def _correction_inputs(self, u: torch.Tensor, physics: torch.Tensor) -> torch.Tensor:
        parts = [u.double()]
        if self.config.physics_input:
            parts.append(physics.to(torch.float64))
        return torch.cat(parts, dim=1)

    def _delta(self, x: torch.Tensor, u: torch.Tensor, member: torch.Tensor | None, context) -> torch.Tensor:
        return self._carried_delta(x, u, member, context, None)[0]

    def _carried_delta(self, x, u, member, context, carry):
        """Physics (its motors carried from the row before, as the physics model's open loop) plus
        the correction."""
        physics, carry = self._physics_delta(x, u, context, carry)
        physics = physics.to(x.device)
        inputs = self._correction_inputs(u, physics).to(x.dtype)
        correction = self.correction._delta(x, inputs, member, context)
        return physics.to(x.dtype) + correction.to(x.dtype), carry

    def _delta_variance(self, x: torch.Tensor, u: torch.Tensor, context) -> tuple[torch.Tensor, torch.Tensor]:
        physics = self._physics_delta(x, u, context)[0].to(x.device)
        inputs = self._correction_inputs(u, physics).to(x.dtype)
        mean, variance = self.correction._delta_variance(x, inputs, context)
        return physics.to(x.dtype) + mean.to(x.dtype), variance

    def _state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        physics_stats, _ = self.physics._state()
        correction_stats, tensors = self.correction._state()
        stats = {
            "physics": physics_stats,
            "physics_channels": list(self.physics.channels),
            "physics_action_unit": self.physics.action_unit,
            "correction": correction_stats,
        }
        return stats, tensors

    def _restore(self, stats: dict, tensors: dict[str, torch.Tensor]) -> None:
        self.physics.channels = tuple(stats["physics_channels"])
        self.physics.n_inputs = 4 + len(self.physics.channels)
        self.physics.action_unit = stats["physics_action_unit"]
        self.physics._restore(stats["physics"], {})
        self.physics.fitted = True
        self.correction = self._make_correction()
        self.correction._restore(stats["correction"], tensors)
        self.correction.fitted = True


__all__ = ["LEARNERS", "ResidualConfig", "ResidualModel"]
