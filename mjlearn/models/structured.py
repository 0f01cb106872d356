"""The structured model of eq. (12): known kinematics, learned forces.

Only the body-velocity and body-rate changes (f_v, f_omega) are learned, by the MLP of eqs. (15)-(16);
the position and attitude follow from them through p-dot = R v and zeta-dot = W omega, integrated
over the control step (kinematics.py) in x's dtype. It needs the full 12-state among the observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.errors import ConfigError
from mjlearn.models.base import register_model
from mjlearn.models.kinematics import integrate
from mjlearn.models.neural import NeuralModel
from mjlearn.models.training import NetworkConfig
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES, wrap_angle


@dataclass(frozen=True)
class StructuredConfig(NetworkConfig):
    """The f_v / f_omega network and the kinematic integration."""

    substeps: int = 4  # Runge-Kutta steps per control step for the kinematics

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"substeps must be a whole number >= 1, got {self.substeps!r}")


@register_model
class StructuredModel(NeuralModel):
    """Eq. (12): learned f_v and f_omega, exact kinematics for p and zeta."""

    name = "structured"
    Config = StructuredConfig

    def _build(self) -> None:
        missing = [v for v in STATE_NAMES if v not in self.variables]
        if missing:
            raise ConfigError(
                f"the structured model needs the full 12-state {list(STATE_NAMES)} among the observations; "
                f"{list(self.variables)} lacks {missing} (use mlp, ensemble or gp for sensor observations)"
            )
        self.index = {
            name: torch.tensor([self.variables.index(v) for v in group], device=self.device)
            for name, group in (
                ("p", STATE_NAMES[0:3]),
                ("v", STATE_NAMES[3:6]),
                ("euler", STATE_NAMES[6:9]),
                ("w", STATE_NAMES[9:12]),
            )
        }
        self.extra = torch.tensor(
            [i for i, v in enumerate(self.variables) if v not in STATE_NAMES],
            dtype=torch.long,
            device=self.device,
        )
        self.dt = load_robot(self.robot).control_dt
        super()._build()

    def _target_columns(self) -> np.ndarray:
        return torch.cat([self.index["v"], self.index["w"], self.extra]).cpu().numpy()  # extras: plain MLP

    def _delta(self, x, u, member, context) -> torch.Tensor:
        change = self._change(self._learned(x, u, context)[0]).to(x.dtype)
        dv, dw = change[:, 0:3], change[:, 3:6]
        p, v, euler, w = (x[:, self.index[k]] for k in ("p", "v", "euler", "w"))
        p1, euler1 = integrate(p, v, v + dv, euler, w, w + dw, self.dt, self.config.substeps)
        delta = torch.empty_like(x)
        delta[:, self.extra] = change[:, 6:]
        delta[:, self.index["p"]] = p1 - p
        delta[:, self.index["euler"]] = wrap_angle(euler1 - euler)
        delta[:, self.index["v"]], delta[:, self.index["w"]] = dv, dw
        return delta
