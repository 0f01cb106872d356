"""Gaussian noise for planners: the numbers of `torch.randn` (CPU, float64) to float32 rounding, ~2.5x faster.

`torch.randn` on the CPU fills a float64 tensor of n >= 16 elements by drawing n uniforms from the
generator, then turning each block of 16 into normals by the Box-Muller transform, one element at a
time (data[j], data[j + 8] = r cos(theta), r sin(theta) with r = sqrt(-2 log(1 - u_j)), theta =
2 pi u_{j+8}); when 16 does not divide n, 16 more uniforms redo the last 16 values. That scalar loop
is ~80 % of its time: a decision of the `random` planner at N = 5000, T = 20 draws 400k normals. `Gaussian`
draws the same float64 uniforms (`torch.rand` consumes the generator identically), forms 1 - u and
2 pi u in float64 and the rest of the transform in float32 with vectorised torch calls, into buffers
kept between calls: each normal is torch.randn's to float32 rounding (a few ulps), so the candidates,
which a learned model reads in float32 anyway, and the plans are unchanged to rounding
(tests/test_fused.py compares it with torch.randn and the generator state after).
"""

from __future__ import annotations

import math

import torch

_ONE = torch.ones((), dtype=torch.float64)


class Gaussian:
    """Standard normal float32 draws of a fixed size n into a kept buffer, as torch.randn(n) would give."""

    def __init__(self, n: int):
        self.n = n
        blocks = n // 16
        self.out = torch.empty(n, dtype=torch.float32)
        self._uniform = torch.empty(n, dtype=torch.float64)
        self._radius, self._angle, self._trig = torch.empty(3, blocks, 8, dtype=torch.float32)
        self._halves = _halves(self._uniform[: 16 * blocks], self.out[: 16 * blocks])

    def draw(self, generator: torch.Generator) -> torch.Tensor:
        """The next n normals of `generator` (the buffer, overwritten by the next draw)."""
        if self.n < 16:  # torch draws these one by one, another way: let it
            return self.out.copy_(torch.randn(self.n, generator=generator, dtype=torch.float64))
        torch.rand(self.n, generator=generator, dtype=torch.float64, out=self._uniform)
        _box_muller(*self._halves, self._radius, self._angle, self._trig)
        if self.n % 16:  # the last 16 values are drawn again
            tail = torch.rand(16, generator=generator, dtype=torch.float64)
            _box_muller(*_halves(tail, self.out[-16:]), *torch.empty(3, 1, 8, dtype=torch.float32))
        return self.out


def draw_rows(generators: list[torch.Generator], n: int) -> torch.Tensor | None:
    """(K, n) float32 normals, row k the next n of generator k as `Gaussian(n).draw` gives them, with
    one transform for all K rows (lockstep flights: each flight's planner noise from its own stream);
    None unless n is a multiple of 16 (a tail would need redrawing row by row: use Gaussian)."""
    if n < 16 or n % 16:
        return None
    uniform = torch.empty(len(generators), n, dtype=torch.float64)
    for row, generator in zip(uniform, generators):
        torch.rand(n, generator=generator, dtype=torch.float64, out=row)
    out = torch.empty(len(generators), n, dtype=torch.float32)
    scratch = torch.empty(3, uniform.numel() // 16, 8, dtype=torch.float32)
    _box_muller(*_halves(uniform.view(-1), out.view(-1)), *scratch)
    return out


def _halves(uniform: torch.Tensor, normal: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The (B, 8) halves of blocks of 16: the uniforms for r and theta, the normals r cos and r sin."""
    u, z = uniform.view(-1, 2, 8), normal.view(-1, 2, 8)
    return u[:, 0], u[:, 1], z[:, 0], z[:, 1]


def _box_muller(
    u_radius: torch.Tensor,
    u_angle: torch.Tensor,
    cosines: torch.Tensor,
    sines: torch.Tensor,
    radius: torch.Tensor,
    angle: torch.Tensor,
    trig: torch.Tensor,
) -> None:
    """Uniforms -> normals, block by block as torch's normal_fill_16 (`radius`, `angle`, `trig`: (B, 8)
    contiguous float32 scratch: cos and sin written straight into the strided halves of the normals
    run as a scalar loop, ~6x slower)."""
    torch.sub(_ONE, u_radius, out=radius).log_().mul_(-2.0).sqrt_()  # 1 - u in float64: (0, 1]
    torch.mul(u_angle, 2.0 * math.pi, out=angle)
    torch.mul(torch.cos(angle, out=trig), radius, out=cosines)
    torch.mul(torch.sin(angle, out=trig), radius, out=sines)
