"""Small torch dynamics models following the DynamicsModel interface, with known behaviour."""

from __future__ import annotations

import torch

from mjlearn.robots.state import STATE_NAMES


class LinearModel:
    """x_next = A x + B (u - hover): a known linear system over the 12-state (or any variables)."""

    n_members = 1
    has_variance = False
    history = 0

    def __init__(
        self, a: torch.Tensor, b: torch.Tensor, hover, variables=STATE_NAMES, robot: str = "crazyflie"
    ):
        self.robot, self.variables, self.device = robot, tuple(variables), torch.device("cpu")
        self.a, self.b = a.double(), b.double()
        self.hover = torch.tensor(hover, dtype=torch.float64)

    def predict(self, x, u, member=None):
        return (x @ self.a.T + (u - self.hover) @ self.b.T).to(x.dtype)

    def predict_with_variance(self, x, u):
        return self.predict(x, u), torch.zeros_like(x)


class HoverLinearModel(LinearModel):
    """MuJoCo's linearisation at hover as a one-step model, plus a constant `bias` on every prediction:
    x_next = x* + A (x - x*) + B (u - u*) + bias (a model that is exact near hover but for the bias)."""

    def __init__(self, robot, bias=None):
        from mjlearn.sim.linearize import hover_linearization

        lin = hover_linearization(robot)
        super().__init__(torch.tensor(lin.A), torch.tensor(lin.B), lin.action, robot=robot.name)
        self.hover_state = torch.tensor(lin.state, dtype=torch.float64)
        self.bias = torch.zeros(12, dtype=torch.float64) if bias is None else torch.as_tensor(bias).double()

    def predict(self, x, u, member=None):
        offset = x.double() - self.hover_state
        return (self.hover_state + super().predict(offset, u).double() + self.bias).to(x.dtype)


class DisagreeingEnsemble(LinearModel):
    """Two members that agree at hover and disagree in proportion to the thrust offset."""

    n_members = 2

    def predict(self, x, u, member=None):
        mean = super().predict(x, u)
        if member is None:
            return mean
        sign = (2.0 * member.to(x.dtype) - 1.0).unsqueeze(1)
        return mean + sign * (u - self.hover).sum(1, keepdim=True) * 10.0


class NaNModel(LinearModel):
    """Predicts NaN for every input: the MPC must fall back to hover."""

    def predict(self, x, u, member=None):
        return torch.full_like(x, float("nan"))


def integrator(robot, gain: float = 1.0) -> LinearModel:
    """12-state model where total thrust offset moves z and nothing else moves: z' = z + gain * sum(du)."""
    b = torch.zeros(12, 4)
    b[2] = gain
    return LinearModel(torch.eye(12), b, robot.hover_thrust)


def double_integrator(robot, dt: float = 0.1) -> LinearModel:
    """z and vz as a double integrator driven by the total thrust offset (per unit mass)."""
    a = torch.eye(12)
    a[2, 5] = dt
    b = torch.zeros(12, 4)
    b[5] = dt / robot.mass
    return LinearModel(a, b, robot.hover_thrust)


__all__ = [
    "STATE_NAMES",
    "DisagreeingEnsemble",
    "HoverLinearModel",
    "LinearModel",
    "NaNModel",
    "double_integrator",
    "integrator",
]
