"""Gaussian noise for planners: the very numbers of `torch.randn` (CPU, float64), drawn ~2x faster.

`torch.randn` on the CPU fills a float64 tensor of n >= 16 elements by drawing n uniforms from the
generator, then turning each block of 16 into normals by the Box-Muller transform, one element at a
time (data[j], data[j + 8] = r cos(theta), r sin(theta) with r = sqrt(-2 log(1 - u_j)), theta =
2 pi u_{j+8}); when 16 does not divide n, 16 more uniforms redo the last 16 values. That scalar loop
is ~80 % of its time: a decision of the `random` planner at N = 5000, T = 20 draws 400k normals. `Gaussian`
draws the same uniforms (`torch.rand` consumes the generator identically) and applies the same
transform with vectorised torch calls into buffers kept between calls, so plans are unchanged to the
last bit of rounding (tests/test_fused.py compares it with torch.randn and the generator state after).
"""

from __future__ import annotations

import math

import torch


class Gaussian:
    """Standard normal float64 draws of a fixed size n into a kept buffer, as torch.randn(n) would give."""

    def __init__(self, n: int):
        self.n = n
        blocks = n // 16
        self.out = torch.empty(n, dtype=torch.float64)
        self._uniform = torch.empty(n, dtype=torch.float64)
        self._radius = torch.empty(blocks, 8, dtype=torch.float64)
        self._angle = torch.empty(blocks, 8, dtype=torch.float64)
        self._trig = torch.empty(blocks, 8, dtype=torch.float64)
        self._pairs = (
            self._uniform[: 16 * blocks].view(blocks, 2, 8),
            self.out[: 16 * blocks].view(blocks, 2, 8),
        )

    def draw(self, generator: torch.Generator) -> torch.Tensor:
        """The next n normals of `generator` (the buffer, overwritten by the next draw)."""
        if self.n < 16:  # torch draws these one by one, another way: let it
            return torch.randn(self.n, generator=generator, dtype=torch.float64, out=self.out)
        torch.rand(self.n, generator=generator, dtype=torch.float64, out=self._uniform)
        uniform, normal = self._pairs
        _box_muller(uniform, normal, self._radius, self._angle, self._trig)
        if self.n % 16:  # the last 16 values are drawn again
            tail = torch.rand(16, generator=generator, dtype=torch.float64).view(1, 2, 8)
            scratch = torch.empty(3, 1, 8, dtype=torch.float64)
            _box_muller(tail, self.out[-16:].view(1, 2, 8), *scratch)
        return self.out


def _box_muller(
    uniform: torch.Tensor, normal: torch.Tensor, radius: torch.Tensor, angle: torch.Tensor, trig: torch.Tensor
) -> None:
    """(B, 2, 8) uniforms -> normals, block by block as torch's normal_fill_16 (`radius`, `angle`,
    `trig`: (B, 8) contiguous scratch: cos and sin written straight into the strided halves of
    `normal` run as a scalar loop, ~6x slower)."""
    torch.mul(uniform[:, 0], -1.0, out=radius).add_(1.0).log_().mul_(-2.0).sqrt_()  # 1 - u: (0, 1]
    torch.mul(uniform[:, 1], 2.0 * math.pi, out=angle)
    torch.mul(torch.cos(angle, out=trig), radius, out=normal[:, 0])
    torch.mul(torch.sin(angle, out=trig), radius, out=normal[:, 1])
