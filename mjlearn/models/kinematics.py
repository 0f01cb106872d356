"""Rigid-body kinematics of the 12-state in torch: what the structured model does not need to learn.

p-dot = R(zeta) v (body velocity to world) and zeta-dot = W(zeta) omega (body rates to ZYX Euler
rates), integrated with classical Runge-Kutta over one control step while v and omega move linearly
from their values at the start of the step to those at its end.
"""

from __future__ import annotations

import torch


def rotation(euler: torch.Tensor) -> torch.Tensor:
    """(N, 3) roll, pitch, yaw -> (N, 3, 3) R = Rz(yaw) Ry(pitch) Rx(roll), body to world."""
    cr, cp, cy = torch.cos(euler).unbind(-1)
    sr, sp, sy = torch.sin(euler).unbind(-1)
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return torch.stack([torch.stack(row, -1) for row in rows], -2)


def euler_rates(euler: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """(N, 3) Euler angles and body rates -> (N, 3) d(roll, pitch, yaw)/dt."""
    roll, pitch = euler[:, 0], euler[:, 1]
    cr, sr, cp, tp = torch.cos(roll), torch.sin(roll), torch.cos(pitch), torch.tan(pitch)
    wx, wy, wz = omega.unbind(-1)
    return torch.stack([wx + sr * tp * wy + cr * tp * wz, cr * wy - sr * wz, (sr * wy + cr * wz) / cp], -1)


def integrate(p, v0, v1, euler, w0, w1, dt: float, substeps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Position and Euler angles after dt, with v and omega linear from (v0, w0) to (v1, w1)."""

    def derivative(tau: float, euler_now: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = tau / dt
        v, w = v0 + s * (v1 - v0), w0 + s * (w1 - w0)
        return torch.einsum("nij,nj->ni", rotation(euler_now), v), euler_rates(euler_now, w)

    h = dt / substeps
    for k in range(substeps):
        t = k * h
        dp1, de1 = derivative(t, euler)
        dp2, de2 = derivative(t + h / 2, euler + h / 2 * de1)
        dp3, de3 = derivative(t + h / 2, euler + h / 2 * de2)
        dp4, de4 = derivative(t + h, euler + h * de3)
        p = p + h / 6 * (dp1 + 2 * dp2 + 2 * dp3 + dp4)
        euler = euler + h / 6 * (de1 + 2 * de2 + 2 * de3 + de4)
    return p, euler
