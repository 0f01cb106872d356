"""Whole-horizon prediction of a fitted network model, as planners need it: few, large torch calls.

`predict` computes one step the readable way: eq. (15)'s features, normalisation, the network,
denormalisation, x + change in float64. Iterated over a planning horizon that is ~45 small torch
calls per step, and on a CPU the per-call overhead, not the arithmetic, is the cost (`mjlearn bench`).
`FusedRollout` computes the same function with the algebra done once per fitted model:

- the input normalisation is folded into the first layer (W' = W / scale, b' = b - mean W') and the
  output scaling and mean into the last; every layer carries its bias as one more input row, fed by
  a constant unit (a buffer column of ones, then one more hidden unit with bias 1), so a layer is one
  matrix product into a buffer kept between calls, then an in-place ReLU;
- states are planned as float32 offsets e_t = x_t - x0 from the current state, so float32 loses
  nothing of the Ionocraft's 1e-5 m steps at 0.5 m (absolute float32 positions would round them to
  6e-8 m); the angle features too: with e an angle's offset, cos(theta0 + e) = cos theta0 -
  2 cos theta0 sin^2(e/2) - sin theta0 sin e (and alike for sin), so a row carries [sin^2(e/2), sin e]
  (one product, one sine, one square per step). Computing the cos of a small angle in float32
  (spacing 6e-8 near 1) would be noise that the input normalisation multiplies by 1 / std ~ 1e4;
- what depends on x0 (the first layer's bias, its response to x0, and the cos/sin weights turned by
  theta0) is one float64 product per decision, [1, x0, cos theta0, sin theta0] through a matrix
  folded once, written into the first layer's rows for [sin^2(e/2), sin e, 1];
- each step's row [offsets, actions, sin^2(e/2), sin e, 1] is written into one buffer laid out in
  time, so a history window and the current row are one strided view of it, with no copy per step;
- an ensemble propagated TS-inf runs as E blocks of rows, one per member, in batched products, so each
  row goes through its own member only (computing every member for every row is E times the work).

A network's linear skip (mjlearn.models.networks) is d more columns of the first layer's product,
kept out of its ReLU, with the identity on the current offsets folded in, so that they give
e_t + the skip's change and the last layer accumulates onto them (no call of its own). A step is
1 + 2 x hidden layers torch calls, and 4 more when angles are fed (the sines are taken in
a contiguous scratch: on the buffer's strided rows torch's sin is a scalar loop, ~10x slower). An
offset-free correction d (mjlearn.dynamics.offset) is added to the last layer's bias row, so every
step's change carries it at no cost per step. Results equal `predict`'s to float32 rounding
(tests/test_fused.py compares states, costs and plans).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from mjlearn.errors import ConfigError


@dataclass(frozen=True)
class FoldedNetwork:
    """A fitted network with its normalisations and biases folded in, for E members (E = 1: an MLP).

    A buffer row (width G = d + 4 + 2a + 1) is [e (d), u (4), sin^2(e/2) (a), sin e (a), 1] for the
    d offsets, 4 actions and a fed angles. For E > 1 every matrix carries a leading member axis; for
    E = 1 it does not, so that `torch.mm` and `torch.bmm` serve the two with the same call.
    """

    first: torch.Tensor  # (.., S * G, k + H + 1) float32: every slot's row -> [skip, hidden, unit]
    # (x0 rows set per call); the first k = `skips` columns are the current offsets plus a linear
    # skip's change, in state units
    moving: torch.Tensor  # (E S (2a + 1) (H + 1), 1 + d + 2a) float64: those rows from [1, x0, cos, sin]
    hidden: tuple[torch.Tensor, ...]  # (.., H + 1, H' + 1) float32, bias in the last row
    last: torch.Tensor  # (.., H + 1, d) float32: output layer, bias in the last row
    select: torch.Tensor  # (d, 2a) float32: [e / 2, e] of each fed angle from the offsets
    angles: torch.Tensor  # (a,) long: observation column of each fed angle
    members: int  # E
    history: int  # K: slots S = K + 1 per step
    width: int  # G
    skips: int = 0  # k: columns of `first` that are a linear skip's change (0 or d), not ReLU units

    @property
    def product(self):
        return torch.mm if self.members == 1 else torch.bmm

    @property
    def accumulate(self):
        return torch.addmm if self.members == 1 else torch.baddbmm


def fold(
    weights: list[torch.Tensor],
    biases: list[torch.Tensor],
    inputs_mean: torch.Tensor,
    inputs_scale: torch.Tensor,
    targets_mean: torch.Tensor,
    targets_scale: torch.Tensor,
    keep: torch.Tensor,
    angle_mask: torch.Tensor,
    history: int,
    skip: torch.Tensor | None = None,
) -> FoldedNetwork:
    """Fold a BatchedMLP's (E, in, out) layers and the Normalizers around it (see the module docstring).

    `weights`/`biases`: the network's layers, the last one's first d outputs being the normalised
    change of every observation column (an ensemble's log-variances after them are dropped); `skip`
    (E, in, d): its linear skip to those outputs, folded as d more first-layer columns kept out of
    the ReLUs and added to each step's change;
    `keep`: fed observation columns; `angle_mask`: which columns are angles. Features per slot are
    encode_window's: [kept non-angle x, cos(kept angles), sin(kept angles), u].
    """
    members, device = weights[0].shape[0], weights[0].device
    d = keep.numel()
    fed_plain = torch.nonzero(keep & ~angle_mask).flatten()
    fed_angles = torch.nonzero(keep & angle_mask).flatten()
    n_plain, a = fed_plain.numel(), fed_angles.numel()
    per_slot, slots = n_plain + 2 * a + 4, history + 1
    if weights[0].shape[1] != slots * per_slot:
        raise ConfigError(f"network input width {weights[0].shape[1]} is not {slots} x {per_slot} features")
    inverse = torch.where(inputs_scale > 0, 1.0 / inputs_scale, torch.zeros_like(inputs_scale))
    w1, b1 = weights[0].double(), biases[0].double()[:, 0]
    skips = 0 if skip is None else d
    if skip is not None:  # [skip (in state units), hidden]: one product, the skip kept out of the ReLU
        w1 = torch.cat([skip.double()[..., :d] * targets_scale.double(), w1], dim=-1)
        b1 = torch.cat([torch.zeros_like(b1[:, :d]), b1], dim=-1)
    w1 = w1 * inverse[None, :, None]  # (E, S * per_slot, k + H): on raw features
    b1 = b1 - torch.einsum("f,efh->eh", inputs_mean, w1)
    units = w1.shape[-1] + 1  # the constant unit
    width = d + 4 + 2 * a + 1
    f64 = {"dtype": torch.float64, "device": device}
    first = torch.zeros(members, slots, width, units, **f64)
    # the x0-dependent rows [sin^2(e/2) (a), sin e (a), 1] of each slot, linear in [1, x0, cos, sin]
    moving = torch.zeros(members, slots, 2 * a + 1, units, 1 + d + 2 * a, **f64)
    constant = 2 * a  # the row of the constant 1 among the x0-dependent rows
    for s in range(slots):
        raw = w1[:, s * per_slot : (s + 1) * per_slot, :]  # [plain, cos, sin, u] rows
        plain, cos_w, sin_w = raw[:, :n_plain], raw[:, n_plain : n_plain + a], raw[:, n_plain + a : -4]
        first[:, s, fed_plain, :-1] = plain  # offsets of the plain columns
        first[:, s, d : d + 4, :-1] = raw[:, -4:]  # actions
        # every slot's response to x0 (its offsets' origin) rides on the current slot's constant,
        # summed here in float64: in float32 the slots' large responses would cancel to noise
        moving[:, -1, constant, :-1, 1 + fed_plain] += plain.transpose(1, 2)
        # cos(theta0 + e) W_c + sin(theta0 + e) W_s = (cos W_c + sin W_s)(1 - 2 sin^2(e/2))
        #                                           + (cos W_s - sin W_c) sin e
        for i in range(a):
            cos_at, sin_at = 1 + d + i, 1 + d + a + i  # where cos theta0_i, sin theta0_i sit in the input
            moving[:, s, i, :-1, cos_at] = -2.0 * cos_w[:, i]
            moving[:, s, i, :-1, sin_at] = -2.0 * sin_w[:, i]
            moving[:, s, a + i, :-1, cos_at] = sin_w[:, i]
            moving[:, s, a + i, :-1, sin_at] = -cos_w[:, i]
            moving[:, -1, constant, :-1, cos_at] += cos_w[:, i]
            moving[:, -1, constant, :-1, sin_at] += sin_w[:, i]
    if skip is not None:  # the skip columns carry e_t itself too: e_t + skip change, one product
        first[:, -1, torch.arange(d), torch.arange(d)] += 1.0
    moving[:, -1, constant, :-1, 0] = b1  # the bias rides on the current slot's constant
    moving[:, -1, constant, -1, 0] = 1.0  # ... and so does the unit: relu(1) = 1
    layers = [
        _with_unit(torch.cat([w.double(), b.double()], dim=1)) for w, b in zip(weights[1:-1], biases[1:-1])
    ]  # each takes the previous layer's [hidden, unit]: the first layer's skip columns stay out
    last = torch.cat([weights[-1].double()[..., :d], biases[-1].double()[..., :d]], dim=1) * targets_scale
    last[:, -1] += targets_mean  # the bias row: bias x scale + mean
    select = torch.zeros(d, 2 * a, dtype=torch.float32, device=device)
    select[fed_angles, torch.arange(a, device=device)] = 0.5
    select[fed_angles, torch.arange(a, 2 * a, device=device)] = 1.0
    squeeze = (lambda t: t[0]) if members == 1 else (lambda t: t)  # noqa: E731
    return FoldedNetwork(
        first=squeeze(first.reshape(members, slots * width, units)).float(),
        moving=moving.reshape(-1, 1 + d + 2 * a),
        hidden=tuple(squeeze(w).float() for w in layers),
        last=squeeze(last).float(),
        select=select,
        angles=fed_angles,
        members=members,
        history=history,
        width=width,
        skips=skips,
    )


def _with_unit(layer: torch.Tensor) -> torch.Tensor:
    """(E, in + 1, out) with the bias in the last row -> one more output unit, constant 1."""
    unit = torch.zeros_like(layer[..., :1])
    unit[:, -1] = 1.0
    return torch.cat([layer, unit], dim=-1)


class FusedRollout:
    """Offsets from x0 of a folded network's predictions over a horizon, all rows at once.

    Buffers, activations and their per-step views are kept between calls of the same shape (an MPC
    asks for the same N x T at every decision), so a step costs its arithmetic calls only.
    """

    def __init__(self, network: FoldedNetwork):
        self.net = network
        self._buffers: dict[tuple, _Buffers] = {}

    def run(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        window: torch.Tensor | None,
        blocks: int,
        offset: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(R, T, 4) actions from x0 (d,) -> (R, T, d) float32 offsets x_t - x0 after each step.

        `window`: the (K, d + 4) float64 rows before x0 (mjlearn.history), shared by every row, or
        (R, K, d + 4) one per row, or None to pad each row with [x0, its first action]. `blocks`:
        the rows are E consecutive blocks of R / E rows, block e predicted by member e (TS-inf); 1
        for an MLP. `offset` (d,): a constant added to every step's change (offset-free MPC's
        disturbance estimate), folded into the last layer's bias row. The result is a view of a
        buffer that the next call of the same shape overwrites.
        """
        net = self.net
        rows, horizon, _ = actions.shape
        key = (rows, horizon, actions.device)
        if key not in self._buffers:
            lead = (rows,) if blocks == 1 else (blocks, rows // blocks)
            self._buffers[key] = _Buffers(net, lead, horizon, x0.shape[-1], actions.device)
        b = self._buffers[key]
        x0 = x0.double()
        b.actions.copy_(actions.reshape(b.actions.shape))
        if net.history:
            self._fill_window(b, x0, window)
        theta0 = x0[net.angles]
        at = torch.cat([x0.new_ones(1), x0, torch.cos(theta0), torch.sin(theta0)])
        b.moving.copy_((net.moving @ at).view(b.moving.shape))  # the first layer's rows for this x0
        last = net.last
        if offset is not None:
            torch.add(net.last[..., -1, :], offset.to(net.last.dtype), out=b.bias)
            last = b.last
        product, accumulate, first, hidden = net.product, net.accumulate, b.first, net.hidden
        scratch, half = b.trig, b.half
        for offsets, flat, trig, features, after in b.steps:
            if trig is not None:  # in a contiguous scratch: on the row's strided view sin is a scalar loop
                torch.mm(flat, net.select, out=scratch).sin_()
                half.mul_(half)  # sin^2(e/2) (square_ on a slice costs 3x more)
                trig.copy_(scratch)
            entry = product(features, first, out=b.hidden[0])
            h = entry[..., net.skips :].relu_() if net.skips else entry.relu_()
            for weight, out in zip(hidden, b.hidden[1:]):
                h = product(h, weight, out=out).relu_()
            # e_{t+1} = e_t + change: the skip columns already hold e_t + the skip's share of it
            accumulate(entry[..., : net.skips] if net.skips else offsets, h, last, out=after)
        return b.result

    def _fill_window(self, b: _Buffers, x0: torch.Tensor, window: torch.Tensor | None) -> None:
        net, d = self.net, x0.shape[-1]
        if window is None:  # no past: every slot is the row [x0, u0] of its own candidate
            b.past_offsets.zero_()
            b.past_actions.copy_(b.actions[..., :1, :].expand(b.past_actions.shape))
            if b.past_trig is not None:
                b.past_trig.zero_()
            return
        past = window if window.dim() == 2 else window.view(*b.past_actions.shape[:-1], d + 4)
        b.past_offsets.copy_(past[..., :d] - x0)  # one (K, d + 4) window for every row, or one per row
        b.past_actions.copy_(past[..., d:])
        if b.past_trig is not None:
            e = past[..., net.angles] - x0[net.angles]
            trig = torch.cat([torch.sin(e / 2).square(), torch.sin(e)], dim=-1)
            b.past_trig.copy_(trig.expand(b.past_trig.shape))


class _Buffers:
    """One rollout shape's buffer, laid out (.., K + T + 1, G) in time, its activations and views."""

    def __init__(self, net: FoldedNetwork, lead: tuple[int, ...], horizon: int, d: int, device):
        k, width = net.history, net.width
        a = (width - d - 5) // 2
        self.data = torch.zeros(*lead, k + horizon + 1, width, dtype=torch.float32, device=device)
        self.data[..., -1] = 1.0  # the constant unit that carries the first layer's bias
        plain, moves, trig = slice(0, d), slice(d, d + 4), slice(d + 4, d + 4 + 2 * a)
        self.actions = self.data[..., k : k + horizon, moves]
        self.past_offsets = self.data[..., :k, plain]
        self.past_actions = self.data[..., :k, moves]
        self.past_trig = self.data[..., :k, trig] if a else None
        self.first = net.first.clone()  # with private x0-dependent rows, set at each call
        self.last = net.last.clone()  # with a private bias row, shifted by a call's offset
        self.bias = self.last[..., -1, :]
        slots = self.first.view(*self.first.shape[:-2], k + 1, width, self.first.shape[-1])
        self.moving = slots[..., d + 4 :, :]  # [sin^2(e/2), sin e, 1] rows of every slot
        units = [net.first.shape[-1], *(w.shape[-1] for w in net.hidden)]
        self.hidden = [torch.empty(*lead, u, dtype=torch.float32, device=device) for u in units]
        self.trig = torch.empty(math.prod(lead), 2 * a, dtype=torch.float32, device=device) if a else None
        self.half = self.trig[:, :a] if a else None  # its sin(e/2) columns
        self.steps = []
        for t in range(horizon):
            now = self.data[..., k + t, :]
            offsets = now[..., plain]
            self.steps.append(
                (
                    offsets,
                    offsets.reshape(-1, d),  # a view: the rows of every block, for the angle product
                    now[..., trig].reshape(-1, 2 * a) if a else None,
                    self.data[..., t : t + k + 1, :].flatten(-2),  # the window and the current row
                    self.data[..., k + t + 1, plain],
                )
            )
        result = self.data[..., k + 1 :, plain]
        self.result = result if len(lead) == 1 else result.reshape(-1, horizon, d)
