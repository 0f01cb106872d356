"""Whole-horizon prediction of a fitted network model, as planners need it: few, large torch calls.

`predict` computes one step the readable way: eq. (15)'s features, normalisation, the network,
denormalisation, x + change in float64. Iterated over a planning horizon that is ~45 small torch
calls per step, and on a CPU the per-call overhead, not the arithmetic, is the cost (`mjlearn bench`).
`FusedRollout` computes the same function with the algebra done once per fitted model:

- the input normalisation is folded into the first layer (W' = W / scale, b' = b - mean W') and the
  output scaling and mean into the last; every layer carries its bias as one more input, fed by a
  constant unit (a buffer row of ones, then one more hidden unit with bias 1), so a layer is one
  matrix product into a buffer kept between calls, then an in-place ReLU;
- states are planned as float32 offsets e_t = x_t - x0 from the current state, so float32 loses
  nothing of the Ionocraft's 1e-5 m steps at 0.5 m (absolute float32 positions would round them to
  6e-8 m); the angle features too: with e an angle's offset, cos(theta0 + e) = cos theta0 -
  2 cos theta0 sin^2(e/2) - sin theta0 sin e (and alike for sin), so a step carries [sin^2(e/2), sin e]
  (one sine and one square per step). Computing the cos of a small angle in float32 (spacing 6e-8
  near 1) would be noise that the input normalisation multiplies by 1 / std ~ 1e4;
- what depends on x0 (the first layer's bias, its response to x0, and the cos/sin weights turned by
  theta0) is one float64 product per decision, [1, x0, cos theta0, sin theta0] through a matrix
  folded once, written into the first layer's columns for [sin^2(e/2), sin e, 1];
- the buffer is laid out step-major and feature by feature, (K + T + 1 steps, G features, R rows):
  each feature of a step is contiguous over the rows, so a history window and the current step are
  one contiguous block (the first product's input, no copy), and a layer is W (out, in) @ h (in, R);
- the first layer also outputs the next step's "carry": the current offsets (plus a linear skip's
  change, mjlearn.models.networks, kept out of the ReLU) and, for each fed angle, [e / 2, e] of
  them; the last layer adds the change to both, straight into the next step's rows, where the sines
  are taken in place on contiguous rows. A step is 1 + 2 x hidden layers torch calls, 2 more when
  angles are fed;
- an ensemble propagated TS-inf runs as E blocks of rows, one per member, so each row goes through its
  own member only (computing every member for every row is E times the work). On a CPU each member's
  block runs on its own (`torch.mm`), tile by tile through the whole horizon: batched products over
  the members (`torch.bmm`, one call a layer for all five) left each member's activations to be
  evicted from the L2 cache by the other four's before its next layer read them (the rollout alone:
  0.82x the time at 1000 x 10 x 5, the same offsets to the bit). A GPU takes every member's rows in
  one batched product;
- on a CPU the rows run in tiles of at most ~1000 (`TILE_BYTES` of buffer and activations a tile,
  within a member's block): each tile goes through the whole horizon while its activations stay
  in the core's L2 cache; one pass over 5000 rows spills them (2 MB a layer) and made the rollout at
  5000 x 20 take 15-30 % longer (a decision 6-8 %). A GPU takes all rows at once;
- in a tile of at least `DIRECT_CARRY_ROWS` rows, the first layer's carry rows are a product of
  their own, written straight into the next step's rows, and the last layer adds the change there in
  place: the accumulating product would otherwise first copy the carry there (into a strided view of
  the buffer), which costs more than the one more call from ~500 rows up (the rollout alone:
  0.96-0.97x at 5000 x 20, and 0.93x at 1000 x 10 for an ensemble's batched products, measured before
  the members ran one by one; the same offsets to the bit). Narrower tiles (the Ionocraft's 50 rows)
  keep one first product a step.

An offset-free correction d (mjlearn.mpc.dynamics.offset) is added to the last layer's bias, so every
step's change carries it at no cost per step. Results equal `predict`'s to float32 rounding
(tests/test_fused.py compares states, costs and plans).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from mjlearn.errors import ConfigError

TILE_BYTES = 1 << 20  # a tile's working set on a CPU: half a typical core's L2 cache
DIRECT_CARRY_ROWS = 500  # tiles this wide write the carry straight into the next step's rows


@dataclass(frozen=True)
class FoldedNetwork:
    """A fitted network with its normalisations and biases folded in, for E members (E = 1: an MLP).

    A step of the buffer (G = m + d + 2a + 1 features) is [u (m), e (d), sin^2(e/2) (a), sin e (a), 1]
    for the m actions (the robot's nu), d offsets and a fed angles. Layers are (out, in): they multiply the buffer's
    (in, R) columns from the left. For E > 1 every matrix carries a leading member axis; for E = 1 it
    does not, so that a member's matrices and an MLP's go through `torch.mm` alike.
    """

    first: torch.Tensor  # (.., c + H + 1, S * G) float32: [carry, hidden, unit] from every slot's
    # features (the x0-dependent columns set per call); carry (c = d + 2a): e_t plus a linear skip's
    # change, then [e / 2, e] of each fed angle of it
    # (E (c + H + 1) S (2a + 1), 1 + d + 2a) float64: those columns from [1, x0, cos, sin]
    moving: torch.Tensor
    hidden: tuple[torch.Tensor, ...]  # (.., H' + 1, H + 1) float32, bias in the last column
    last: torch.Tensor  # (.., c, H + 1) float32: output layer onto the carry, bias in the last column
    select: torch.Tensor  # (d, 2a) float32: [e / 2, e] of each fed angle from the offsets
    angles: torch.Tensor  # (a,) long: observation column of each fed angle
    members: int  # E
    history: int  # K: slots S = K + 1 per step
    width: int  # G
    actions: int = 4  # m: the actions' rows at the start of each slot

    @property
    def carry(self) -> int:
        """c: the first layer's outputs that skip the ReLUs and the next step's rows they land in."""
        return self.last.shape[-2]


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
    actions: int = 4,
) -> FoldedNetwork:
    """Fold a BatchedMLP's (E, in, out) layers and the Normalizers around it (see the module docstring).

    `weights`/`biases`: the network's layers, the last one's first d outputs being the normalised
    change of every observation column (an ensemble's log-variances after them are dropped); `skip`
    (E, in, d): its linear skip to those outputs, folded into the carry; `actions`: the u columns (m);
    `keep`: fed observation columns; `angle_mask`: which columns are angles. Features per slot are
    encode_window's: [kept non-angle x, cos(kept angles), sin(kept angles), u].

    Raises ConfigError when the network's input width is not that of `history` + 1 such slots.
    """
    d = keep.numel()
    fed_plain = torch.nonzero(keep & ~angle_mask).flatten()
    fed_angles = torch.nonzero(keep & angle_mask).flatten()
    per_slot, slots = fed_plain.numel() + 2 * fed_angles.numel() + actions, history + 1
    if weights[0].shape[1] != slots * per_slot:
        raise ConfigError(f"network input width {weights[0].shape[1]} is not {slots} x {per_slot} features")
    w1, b1 = _raw_first_layer(weights[0], biases[0], skip, inputs_mean, inputs_scale, targets_scale, d)
    first, moving = _slot_layers(w1, b1, fed_plain, fed_angles, slots, actions, d)
    layers = [
        _with_unit(torch.cat([w.double(), b.double()], dim=1)) for w, b in zip(weights[1:-1], biases[1:-1])
    ]  # each takes the previous layer's [hidden, unit]: the first layer's carry stays out
    last = torch.cat([weights[-1].double()[..., :d], biases[-1].double()[..., :d]], dim=1) * targets_scale
    last[:, -1] += targets_mean  # the bias row: bias x scale + mean
    select = torch.zeros(d, 2 * fed_angles.numel(), dtype=torch.float64, device=w1.device)
    select[fed_angles, torch.arange(fed_angles.numel(), device=w1.device)] = 0.5
    select[fed_angles, torch.arange(fed_angles.numel(), 2 * fed_angles.numel(), device=w1.device)] = 1.0
    first, moving, last = (_with_angles(t, select, d) for t in (first, moving.transpose(-1, -2), last))
    return _packed(first, moving, layers, last, select, fed_angles, history, actions)


def _raw_first_layer(
    weight: torch.Tensor,
    bias: torch.Tensor,
    skip: torch.Tensor | None,
    inputs_mean: torch.Tensor,
    inputs_scale: torch.Tensor,
    targets_scale: torch.Tensor,
    d: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The first layer on raw (unnormalised) features, float64, with the carry's d outputs before
    the hidden ones: (E, S * per_slot, d + H) weights and (E, d + H) biases. The carry is a linear
    skip's change in state units (zero without a skip), one product with the hidden units but kept
    out of the ReLU."""
    inverse = torch.where(inputs_scale > 0, 1.0 / inputs_scale, torch.zeros_like(inputs_scale))
    w1, b1 = weight.double(), bias.double()[:, 0]
    carried = (
        torch.zeros_like(w1[..., :d]) if skip is None else skip.double()[..., :d] * targets_scale.double()
    )
    w1 = torch.cat([carried, w1], dim=-1) * inverse[None, :, None]
    b1 = torch.cat([torch.zeros_like(b1[:, :d]), b1], dim=-1) - torch.einsum("f,efh->eh", inputs_mean, w1)
    return w1, b1


def _slot_layers(
    w1: torch.Tensor,
    b1: torch.Tensor,
    fed_plain: torch.Tensor,
    fed_angles: torch.Tensor,
    slots: int,
    m: int,
    d: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The first layer laid out on the buffer's slots, float64: `first` (E, S, G, units) from each
    slot's [u, e, .., 1] rows, and `moving` (E, S, 2a + 1, units, 1 + d + 2a), the x0-dependent rows
    [sin^2(e/2) (a), sin e (a), 1] of each slot as linear in [1, x0, cos theta0, sin theta0]."""
    members, units = w1.shape[0], w1.shape[-1] + 1  # + the constant unit
    n_plain, a = fed_plain.numel(), fed_angles.numel()
    f64 = {"dtype": torch.float64, "device": w1.device}
    first = torch.zeros(members, slots, m + d + 2 * a + 1, units, **f64)
    moving = torch.zeros(members, slots, 2 * a + 1, units, 1 + d + 2 * a, **f64)
    constant = 2 * a  # the row of the constant 1 among the x0-dependent rows
    per_slot = n_plain + 2 * a + m
    for s in range(slots):
        raw = w1[:, s * per_slot : (s + 1) * per_slot, :]  # [plain, cos, sin, u] rows
        plain, cos_w, sin_w = raw[:, :n_plain], raw[:, n_plain : n_plain + a], raw[:, n_plain + a : -m]
        first[:, s, m + fed_plain, :-1] = plain  # offsets of the plain columns
        first[:, s, :m, :-1] = raw[:, -m:]  # actions
        # every slot's response to x0 (its offsets' origin) rides on the current slot's constant,
        # summed here in float64: in float32 the slots' large responses would cancel to noise
        moving[:, -1, constant, :-1, 1 + fed_plain] += plain.transpose(1, 2)
        _angle_columns(moving, s, cos_w, sin_w, d)
    first[:, -1, m + torch.arange(d), torch.arange(d)] += 1.0  # the carry holds e_t itself too
    moving[:, -1, constant, :-1, 0] = b1  # the bias rides on the current slot's constant
    moving[:, -1, constant, -1, 0] = 1.0  # ... and so does the unit: relu(1) = 1
    return first, moving


def _angle_columns(moving: torch.Tensor, s: int, cos_w: torch.Tensor, sin_w: torch.Tensor, d: int) -> None:
    """Write slot `s`'s angle weights, turned by theta0, into `moving` (in place), using
    cos(theta0 + e) W_c + sin(theta0 + e) W_s = (cos W_c + sin W_s)(1 - 2 sin^2(e/2))
                                              + (cos W_s - sin W_c) sin e."""
    a = cos_w.shape[1]
    constant = 2 * a
    for i in range(a):
        cos_at, sin_at = 1 + d + i, 1 + d + a + i  # where cos theta0_i, sin theta0_i sit in the input
        moving[:, s, i, :-1, cos_at] = -2.0 * cos_w[:, i]
        moving[:, s, i, :-1, sin_at] = -2.0 * sin_w[:, i]
        moving[:, s, a + i, :-1, cos_at] = sin_w[:, i]
        moving[:, s, a + i, :-1, sin_at] = -cos_w[:, i]
        moving[:, -1, constant, :-1, cos_at] += cos_w[:, i]
        moving[:, -1, constant, :-1, sin_at] += sin_w[:, i]


def _packed(
    first: torch.Tensor,
    moving: torch.Tensor,
    layers: list[torch.Tensor],
    last: torch.Tensor,
    select: torch.Tensor,
    angles: torch.Tensor,
    history: int,
    m: int,
) -> FoldedNetwork:
    """The folded float64 layers as the float32 (out, in) matrices a step multiplies; an MLP's
    (E = 1) without the member axis, so that it and an ensemble's member go through `torch.mm` alike."""
    members, slots, width = first.shape[:3]
    squeeze = (lambda t: t[0]) if members == 1 else (lambda t: t)  # noqa: E731
    return FoldedNetwork(
        first=squeeze(first.reshape(members, slots * width, -1).transpose(1, 2)).float().contiguous(),
        moving=moving.permute(0, 4, 1, 2, 3).reshape(-1, moving.shape[-2]),  # (E, units, S, 2a + 1) rows
        hidden=tuple(squeeze(w.transpose(1, 2)).float().contiguous() for w in layers),
        last=squeeze(last.transpose(1, 2)).float().contiguous(),
        select=select.float(),
        angles=angles,
        members=members,
        history=history,
        width=width,
        actions=m,
    )


def _with_unit(layer: torch.Tensor) -> torch.Tensor:
    """(E, in + 1, out) with the bias in the last row -> one more output unit, constant 1."""
    unit = torch.zeros_like(layer[..., :1])
    unit[:, -1] = 1.0
    return torch.cat([layer, unit], dim=-1)


def _with_angles(layer: torch.Tensor, select: torch.Tensor, d: int) -> torch.Tensor:
    """(.., d + rest) outputs whose first d are offsets -> (.., d + 2a + rest): [e / 2, e] of each fed
    angle of those offsets inserted after them, so the next step's sine arguments come out of the
    same product."""
    return torch.cat([layer[..., :d], layer[..., :d] @ select, layer[..., d:]], dim=-1)


class FusedRollout:
    """Offsets from x0 of a folded network's predictions over a horizon, every row in one call (on a
    CPU in cache-sized tiles, an ensemble member by member).

    Buffers, activations and their per-step views are kept between calls of the same shape (an MPC
    asks for the same N x T at every decision), so a step costs its arithmetic calls only.
    """

    def __init__(self, network: FoldedNetwork, tile_rows: int | None = None, by_member: bool | None = None):
        """`tile_rows`: rows a tile on a CPU (None: as many as fit `TILE_BYTES`); `by_member`: an
        ensemble's members one after another (None: on a CPU; see the module docstring).

        Raises ConfigError for a `tile_rows` that is not a positive integer or None."""
        if tile_rows is not None and not (isinstance(tile_rows, int) and tile_rows >= 1):
            raise ConfigError(f"tile_rows must be an integer >= 1 or None, got {tile_rows!r}")
        self.net, self.tile_rows, self.by_member = network, tile_rows, by_member
        self._buffers: dict[tuple, _Buffers] = {}

    def run(
        self,
        x0: torch.Tensor,
        actions: torch.Tensor,
        window: torch.Tensor | None,
        blocks: int,
        offset: torch.Tensor | None = None,
        destinations: torch.Tensor | None = None,
        shared: bool = False,
    ) -> torch.Tensor:
        """(R, T, nu) actions from x0 (d,) -> (R, T, d) float32 offsets x_t - x0 after each step.

        `window`: the (K, d + 4) float64 rows before x0 (mjlearn.data.history), shared by every row, or
        (R, K, d + 4) one per row, or None to pad each row with [x0, its first action]. `blocks`:
        the rows are E consecutive blocks of R / E rows, block e predicted by member e (TS-inf); 1
        for an MLP. `shared`: instead, every block is all R rows (and a per-row window's), so R E rows
        come out, block e's row i at i E + e. `offset` (d,): a constant added to every step's change
        (offset-free MPC's disturbance estimate), folded into the last layer's bias. `destinations`
        (R,): for E blocks, the result's row that each input row's prediction goes to (None: the same).
        Per block (lockstep flights, mjlearn.mpc.lockstep: block e is episode e's candidates through its
        own model): `x0` (E, d), `offset` (E, d) and `window` (E, K, d + 4), one of each per block.
        The result is a new tensor, laid out step-major (a (T, d, R) tensor's view) for one block and
        for E blocks whose rows interleave (`shared`, or `destinations` i E + e), candidate-major for
        other E blocks.
        """
        rows, horizon, _ = actions.shape
        b = self._buffers_for(
            rows * blocks if shared else rows, horizon, blocks, x0.shape[-1], actions.device
        )
        x0 = x0.double()
        b.actions.copy_(b.columns(actions, shared))
        if self.net.history:
            self._fill_window(b, x0, window, shared)
        self._set_origin(b, x0, blocks)
        self._set_offset(b, offset)
        for tile in b.tiles:  # each through the whole horizon, its activations kept in cache
            _run_tile(tile)
        return b.result(b.interleaved if shared else destinations)

    def _buffers_for(self, rows: int, horizon: int, blocks: int, d: int, device: torch.device) -> _Buffers:
        """The buffers of runs of this shape, made at the first such run and kept."""
        key = (rows, horizon, device)
        if key not in self._buffers:
            tile = self.tile_rows or rows_per_tile(self.net, device)
            by_member = device.type == "cpu" if self.by_member is None else self.by_member
            self._buffers[key] = _Buffers(
                self.net, blocks, rows // blocks, horizon, d, tile, device, by_member
            )
        return self._buffers[key]

    def _set_origin(self, b: _Buffers, x0: torch.Tensor, blocks: int) -> None:
        """The first layer's x0-dependent columns for this x0 (or one x0 per block), in float64."""
        theta0 = x0.index_select(-1, self.net.angles)
        at = torch.cat([x0.new_ones(*x0.shape[:-1], 1), x0, torch.cos(theta0), torch.sin(theta0)], dim=-1)
        if x0.dim() == 1:
            moving = self.net.moving @ at
        else:  # an x0 per block: each block's columns from its own
            moving = torch.bmm(self.net.moving.view(blocks, -1, at.shape[-1]), at.unsqueeze(-1))
        b.moving.copy_(moving.view(b.moving.shape))

    def _set_offset(self, b: _Buffers, offset: torch.Tensor | None) -> None:
        """The last layer's bias shifted by an offset-free correction (and [e / 2, e] of its angles)."""
        bias = self.net.last[..., :, -1]
        if offset is None:
            b.bias.copy_(bias)
        else:
            offset = offset.to(bias.dtype)
            torch.add(bias, torch.cat([offset, offset @ self.net.select], dim=-1), out=b.bias)

    def tiles(self, rows: int, horizon: int, device: torch.device) -> list[_Tile]:
        """The tiles that runs of R = `rows` rows over `horizon` steps on `device` (the actions'
        `.device`, `cuda:0` rather than `cuda`) go through, in order (what `mjlearn bench` times the
        products of). Raises ConfigError before such a run."""
        key = (rows, horizon, torch.device(device))
        if key not in self._buffers:
            raise ConfigError(f"no rollout of {rows} rows over {horizon} steps on {device} has run yet")
        return self._buffers[key].tiles

    def _fill_window(self, b: _Buffers, x0: torch.Tensor, window: torch.Tensor | None, shared: bool) -> None:
        net, d = self.net, x0.shape[-1]
        if window is None:  # no past: every slot is the row [x0, u0] of its own candidate
            b.past_offsets.zero_()
            b.past_actions.copy_(b.actions[..., :1, :, :].expand(b.past_actions.shape))
            if b.past_trig is not None:
                b.past_trig.zero_()
            return
        # one (K, d + 4) window for every row (broadcast over the rows), or one per row; with an x0 per
        # block, one (E, K, d + 4) window per block
        past = window[..., None] if window.dim() == x0.dim() + 1 else b.columns(window, shared)
        b.past_offsets.copy_(past[..., :d, :] - x0[..., None, :, None])
        b.past_actions.copy_(past[..., d:, :])
        if b.past_trig is not None:
            e = past[..., net.angles, :] - x0.index_select(-1, net.angles)[..., None, :, None]
            b.past_trig.copy_(torch.cat([torch.sin(e / 2).square(), torch.sin(e)], dim=-2))


def _run_tile(tile: _Tile) -> None:
    """One tile's rows through the whole horizon: 1 + 2 x hidden layers calls a step (see the module
    docstring), writing each step's offsets into the next step's rows."""
    layers, scratch = tile.layers, tile.scratch
    product, accumulate, hidden, last = layers.product, layers.accumulate, layers.hidden, layers.last
    first, carried, unit_rows = layers.first, layers.carried, layers.units
    entry, units, carry = scratch.entry, scratch.units, scratch.carry
    activations, direct = scratch.activations, scratch.direct_carry
    for features, after, trig, half in tile.steps:
        if direct:  # the carry straight into the next step's rows (see DIRECT_CARRY_ROWS)
            product(carried, features, out=after)
            h = product(unit_rows, features, out=units).relu_()
        else:
            product(first, features, out=entry)
            h = units.relu_()
        for weight, out in zip(hidden, activations):
            h = product(weight, h, out=out).relu_()
        # e_{t+1} and [e / 2, e] of its angles: the carry plus the change
        accumulate(after if direct else carry, last, h, out=after)
        if trig is not None:  # [sin^2(e/2), sin e] in place, on contiguous rows
            trig.sin_()
            half.mul_(half)


class _Buffers:
    """One rollout shape's buffer, laid out (.., K + T + 1, G, R / E) step-major, its activations and views."""

    def __init__(
        self,
        net: FoldedNetwork,
        blocks: int,
        block: int,
        horizon: int,
        d: int,
        tile: int,
        device: torch.device,
        by_member: bool,
    ):
        k, width, m = net.history, net.width, net.actions
        a = (width - d - m - 1) // 2
        lead = () if blocks == 1 else (blocks,)
        self.blocks, self.block = blocks, block
        self.data = torch.zeros(*lead, k + horizon + 1, width, block, dtype=torch.float32, device=device)
        self.data[..., -1, :] = 1.0  # the constant unit that carries the first layer's bias
        moves, plain, trig = slice(0, m), slice(m, m + d), slice(m + d, m + d + 2 * a)
        self.actions = self.data[..., k : k + horizon, moves, :]
        self.past_offsets = self.data[..., :k, plain, :]
        self.past_actions = self.data[..., :k, moves, :]
        self.past_trig = self.data[..., :k, trig, :] if a else None
        self.first = net.first.clone()  # with private x0-dependent columns, set at each call
        self.last = net.last.clone()  # with a private bias column, shifted by a call's offset
        self.bias = self.last[..., :, -1]
        slots = self.first.view(*self.first.shape[:-1], k + 1, width)
        self.moving = slots[..., m + d :]  # [sin^2(e/2), sin e, 1] columns of every slot
        by_member = by_member and blocks > 1  # each member's block through its own layers
        parts = [(e, self.data[e]) for e in range(blocks)] if by_member else [(None, self.data)]
        batch = () if by_member else lead  # the activations' member axis
        # tiles of near-equal width: at most two widths, one set of activations each
        count = -(-block // tile)
        bounds = [i * block // count for i in range(count + 1)]
        scratch: dict[int, _Activations] = {}
        self.tiles: list[_Tile] = []
        for member, data in parts:
            layers = _Layers.of(self.first, net.hidden, self.last, net.carry, member)
            for low, high in zip(bounds, bounds[1:]):
                if high - low not in scratch:
                    scratch[high - low] = _Activations(net, batch, high - low, device)
                steps = _step_views(data[..., low:high], k, horizon, d, a, net.carry, m)
                self.tiles.append(_Tile(layers, scratch[high - low], steps))
        self._offsets = self.data[..., k + 1 :, plain, :]  # (.., T, d, R / E)
        rows = torch.arange(block * blocks, device=device)
        self.interleaved = (rows % block) * blocks + rows // block  # block e's row i -> row i E + e

    def columns(self, rows: torch.Tensor, shared: bool = False) -> torch.Tensor:
        """(R, T, c) rows -> their (.., T, c, R / E) view in the buffer's layout (`shared`: (R / E, T,
        c) rows, the same in every block: (T, c, R / E), broadcast over the blocks)."""
        _, steps, c = rows.shape
        if self.blocks == 1 or shared:
            return rows.permute(1, 2, 0)
        return rows.view(self.blocks, self.block, steps, c).permute(0, 2, 3, 1)

    def result(self, destinations: torch.Tensor | None) -> torch.Tensor:
        """(R, T, d) offsets after each step, copied out of the buffer (E blocks: to `destinations`)."""
        if self.blocks == 1:  # a contiguous (T, d, R) copy: the objective reads it step-major
            return self._offsets.clone().permute(2, 0, 1)
        if destinations is not None and torch.equal(destinations, self.interleaved):
            # member = row % E, as TS-inf spreads them: block e's row i is row i E + e, so a step-major
            # (T, d, R / E, E) copy is (T, d, R) with the rows in order (twice as fast as candidate-major)
            by_step = self._offsets.permute(1, 2, 3, 0)
            out = by_step.new_empty(by_step.shape).copy_(by_step)
            return out.view(*by_step.shape[:2], -1).permute(2, 0, 1)
        grouped = self._offsets.permute(0, 3, 1, 2)  # (E, R / E, T, d)
        out = grouped.new_empty(self.blocks * self.block, *grouped.shape[-2:])
        if destinations is None:  # into `out`: a reshape may be a view of the buffer (one row a block)
            return out.view(grouped.shape).copy_(grouped).view(out.shape)
        return out.index_copy_(0, destinations, grouped.reshape(out.shape))


@dataclass(frozen=True)
class _Layers:
    """The products a tile's rows go through: one member's (or an MLP's) matrices with `torch.mm`, or
    every member's at once, a leading member axis, with `torch.bmm`."""

    first: torch.Tensor  # [carry, hidden, unit] rows of the first layer
    carried: torch.Tensor  # its carry rows
    units: torch.Tensor  # and the rest
    hidden: tuple[torch.Tensor, ...]
    last: torch.Tensor
    product: Callable[..., torch.Tensor]
    accumulate: Callable[..., torch.Tensor]

    @classmethod
    def of(
        cls,
        first: torch.Tensor,
        hidden: tuple[torch.Tensor, ...],
        last: torch.Tensor,
        carry: int,
        member: int | None,
    ) -> _Layers:
        """Views of the layers; `member`: the index on their leading member axis to take one member's
        (None: all of them, or an MLP's layers, which have no member axis)."""
        if member is not None:
            first, hidden, last = first[member], tuple(w[member] for w in hidden), last[member]
        batched = first.dim() == 3
        return cls(
            first=first,
            carried=first[..., :carry, :],
            units=first[..., carry:, :],
            hidden=hidden,
            last=last,
            product=torch.bmm if batched else torch.mm,
            accumulate=torch.baddbmm if batched else torch.addmm,
        )


@dataclass(frozen=True)
class _Tile:
    """Rows that go through the whole horizon together: the layers they go through, their scratch
    activations and, per step, their views of the buffer (`_step_views`)."""

    layers: _Layers
    scratch: _Activations
    steps: list[tuple]


class _Activations:
    """A tile's first-layer outputs ([carry, hidden, unit]) and hidden activations, (.., units, n),
    and whether the tile writes its carry straight into the buffer (`DIRECT_CARRY_ROWS`)."""

    def __init__(self, net: FoldedNetwork, lead: tuple[int, ...], n: int, device):
        self.direct_carry = n >= DIRECT_CARRY_ROWS
        f32 = {"dtype": torch.float32, "device": device}
        self.entry = torch.empty(*lead, net.first.shape[-2], n, **f32)
        # a tile that writes its carry directly leaves `carry` unused and fills `units` alone
        self.carry, self.units = self.entry[..., : net.carry, :], self.entry[..., net.carry :, :]
        self.activations = [torch.empty(*lead, w.shape[-2], n, **f32) for w in net.hidden]


def _step_views(data: torch.Tensor, k: int, horizon: int, d: int, a: int, c: int, m: int) -> list[tuple]:
    """Per step, a tile's views of the buffer: the first product's input (the window and the current
    step), the next step's carry rows (the last layer adds the change to them; in a tile that writes
    its carry directly, the first layer's carry product fills them first), and their sine rows (all
    and sin(e/2)); `m` actions lead each row."""
    steps = []
    for t in range(horizon):
        after = data[..., k + t + 1, m : m + c, :]  # the next step's [e, [e / 2, e] of angles]
        steps.append(
            (
                data[..., t : t + k + 1, :, :].flatten(-3, -2),  # the window and the current step
                after,
                after[..., d:, :] if a else None,
                after[..., d : d + a, :] if a else None,
            )
        )
    return steps


def rows_per_tile(net: FoldedNetwork, device: torch.device) -> int:
    """Rows a tile (of each member's block): all of them on a GPU; on a CPU as many as keep a step's
    working set (its input, first-layer outputs, hidden activations and output rows) within
    `TILE_BYTES`. An ensemble's members run one after another on a CPU, so the budget is a member's."""
    if device.type != "cpu":
        return 2**62
    floats = net.first.shape[-1] + net.first.shape[-2] + sum(w.shape[-2] for w in net.hidden) + net.carry
    return max(1, TILE_BYTES // (4 * floats))
