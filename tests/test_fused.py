"""The fast prediction path (models.fused, offsets from x0, one-call noise) against the readable one.

Planners must be unchanged by it: same seed, same candidates, same costs and the same plan, to float
rounding; and float32 offsets must still resolve the Ionocraft's tiny steps.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)
from rounding import sum_rounding

from mjlearn.data.history import pad, shift
from mjlearn.errors import ConfigError
from mjlearn.models import make_model
from mjlearn.models.fused import DIRECT_CARRY_ROWS, FusedRollout
from mjlearn.mpc.dynamics import LearnedDynamics
from mjlearn.mpc.dynamics.base import HorizonModel
from mjlearn.mpc.dynamics.offset import OffsetFreeDynamics, OffsetModel
from mjlearn.mpc.planners import make_planner
from mjlearn.mpc.planners.noise import Gaussian
from mjlearn.robots import load_robot
from mjlearn.suite.objectives import make_objective

IONOCRAFT, CRAZYFLIE = load_robot("ionocraft"), load_robot("crazyflie")


class StepByStep:
    """The model seen only through `predict`: LearnedDynamics then iterates it in float64, the
    readable reference the fused path must match."""

    def __init__(self, model):
        self.model = model
        for name in ("variables", "device", "n_members", "has_variance", "history"):
            setattr(self, name, getattr(model, name))

    def predict(self, x, u, member=None, context=None):
        return self.model.predict(x, u, member, context)

    def predict_with_variance(self, x, u, context=None):
        return self.model.predict_with_variance(x, u, context)


@pytest.fixture(scope="module")
def models():
    data = {"ionocraft": flight(), "crazyflie": flight("crazyflie", episodes=6, steps=100)}
    fitted = {}
    for robot, name, options in (
        ("ionocraft", "mlp", {"invariant_inputs": True}),
        ("ionocraft", "mlp", {"history": 2, "layers": 3}),
        ("crazyflie", "mlp", {}),
        ("crazyflie", "ensemble", {"history": 1, "layers": 1}),
        ("crazyflie", "mlp", {"linear_skip": True, "history": 1}),
        ("crazyflie", "ensemble", {"linear_skip": True, "layers": 3}),
    ):
        model = make_model(name, robot, data[robot].variables, epochs=15, **options)
        model.fit(data[robot])
        fitted[(robot, name, tuple(options))] = model
    return data, fitted


def candidates(robot, n, horizon, seed=0, spread=0.3):
    rng = np.random.default_rng(seed)
    actions = robot.hover_thrust * (1 + spread * rng.standard_normal((n, horizon, 4)))
    return torch.from_numpy(np.clip(actions, robot.ctrl_low, robot.ctrl_high))


@torch.no_grad()
def _float32_bound(model, x0, actions):
    """(T, d) bound on how far two float32 evaluations of `model` iterated from x0 (d,) over `actions`
    (T, 4), with no past, may drift apart, whatever order a CPU's BLAS sums in: each step's network
    sums round by at most n eps32 of their absolute terms (Higham's worst case), n the terms summed
    over the layers; those terms are the network run with |W| on |inputs| (then through the output
    scale), and the float32 carry adds eps32 |x_t - x0|. Summed over the steps, for two paths. Being a
    worst case it is loose (measured errors are 1e-4 to 1e-2 of it), most on columns that hardly move."""
    net, eps32 = model._network(), torch.finfo(torch.float32).eps
    terms = sum(weight.shape[-2] + 1 for weight in net.weights)
    x, u = x0[None], actions[:, None]
    context = pad(x, u[0], model.history)
    total, bounds = torch.zeros_like(x0), []
    for t in range(actions.shape[0]):
        features = model.inputs.normalize(model._encode(x, u[t], context)).abs()
        h = features
        for weight, bias in zip(net.weights, net.biases):
            h = bias.abs().double() + h @ weight.abs().double()
        means = h[..., : len(model.columns)]
        if net.skip is not None:
            means = means + features @ net.skip.abs().double()
        magnitude = torch.zeros_like(x0)
        magnitude[model.columns] = means.amax(dim=(0, 1)) * model.targets.scale + model.targets.mean.abs()
        x_next = model.predict(x, u[t], None, context)
        if model.history:
            context = shift(context, x, u[t])
        x = x_next
        total = total + magnitude + (x[0] - x0).abs()
        bounds.append(2 * terms * eps32 * total)
    return torch.stack(bounds)


def _assert_stepwise(model, x0, actions, member, context, fast):
    """`fast` (R, T, d) offsets are `predict` iterated from x0 through `context` (R, K, d + 4), to float32 rounding."""
    x, reference = x0.expand(actions.shape[0], -1), []
    for t in range(actions.shape[1]):
        x_next = model.predict(x, actions[:, t], member, context)
        if model.history:
            context = shift(context, x, actions[:, t])
        x = x_next
        reference.append(x)
    change = torch.stack(reference, 1) - x0
    scale = change.abs().amax(dim=(0, 1)).clamp(min=1e-12)
    error = ((fast.double() - change).abs().amax(dim=(0, 1)) / scale).max()
    assert error < 1e-4, (model.robot, model.name, float(error))


@contextmanager
def tiles_of(model, rows: int | None, by_member: bool | None = None):
    """The model's fused rollout run in tiles of `rows` rows (None: its own, from the cache budget),
    an ensemble's members one after another or batched (None: the device's default)."""
    own = model._fused
    custom = rows is not None or by_member is not None
    model._fused = FusedRollout(model.folded(), tile_rows=rows, by_member=by_member) if custom else own
    try:
        yield
    finally:
        model._fused = own


@pytest.mark.parametrize("tile_rows", [None, 3])  # all 20 rows at once, or tiles of 3 (4 of an ensemble's 4)
@pytest.mark.parametrize("shuffled", [False, True])  # an ensemble's members as TS-inf spreads them, or not
@pytest.mark.parametrize("by_member", [None, False])  # a CPU's member by member, or a GPU's batched members
def test_fused_rollout_equals_predict_iterated_step_by_step(models, shuffled, tile_rows, by_member):
    data, fitted = models
    for (robot_name, _, _), model in fitted.items():
        with tiles_of(model, tile_rows, by_member):
            _check_fused_rollout(data, robot_name, model, shuffled)


def test_an_ensemble_runs_member_by_member_on_a_cpu_and_batched_when_asked(models):
    """On a CPU each member's tiles go through that member's own (2-D) layers; batched, one tile set
    goes through every member's layers at once: the same offsets (to the bit with MKL; to float32
    rounding with a BLAS whose batched kernels sum in another order)."""
    data, fitted = models
    model = next(m for m in fitted.values() if m.n_members > 1)
    x0 = torch.from_numpy(data["crazyflie"].observations[40])
    actions = candidates(load_robot("crazyflie"), 8, 6)
    out = {}
    for by_member in (None, False):
        fused = FusedRollout(model.folded(), by_member=by_member)
        out[by_member] = fused.run(x0, actions, None, blocks=model.n_members, shared=True)
        tiles = fused.tiles(8 * model.n_members, 6, torch.device("cpu"))
        assert len(tiles) == (model.n_members if by_member is None else 1)
        assert {tile.layers.first.dim() for tile in tiles} == {2 if by_member is None else 3}
    torch.testing.assert_close(out[None], out[False], rtol=1e-5, atol=1e-7)
    with pytest.raises(ConfigError, match="no rollout of 9 rows"):
        fused.tiles(9, 6, torch.device("cpu"))


def test_tile_rows_must_be_a_positive_integer(models):
    _, fitted = models
    model = next(iter(fitted.values()))
    for bad in (0, -2, 2.5, "10"):
        with pytest.raises(ConfigError, match="tile_rows"):
            FusedRollout(model.folded(), tile_rows=bad)


@pytest.mark.parametrize("by_member", [None, False])  # a CPU's member by member, or a GPU's batched members
def test_tiles_that_write_the_carry_directly_equal_predict_step_by_step(models, by_member):
    """Tiles of DIRECT_CARRY_ROWS rows (a member's) take the first layer's carry rows straight into the
    buffer, narrower ones through the first layer's scratch: both are `predict` iterated."""
    data, fitted = models
    for (robot_name, _, _), model in fitted.items():
        for tile_rows in (DIRECT_CARRY_ROWS, DIRECT_CARRY_ROWS - 1):
            with tiles_of(model, tile_rows, by_member):
                _check_fused_rollout(data, robot_name, model, True, DIRECT_CARRY_ROWS * model.n_members)
                tiles = [tile for buffers in model._fused._buffers.values() for tile in buffers.tiles]
                assert {tile.scratch.direct_carry for tile in tiles} == {tile_rows >= DIRECT_CARRY_ROWS}


def _check_fused_rollout(data, robot_name, model, shuffled, rows=20):
    """The fused rollout of `model` from a dataset state against `predict` step by step."""
    robot = load_robot(robot_name)
    x0 = torch.from_numpy(data[robot_name].observations[40])
    actions = candidates(robot, rows, 8)
    k, d = model.history, len(model.variables)
    window = torch.from_numpy(data[robot_name].observations[40 - k : 40]) if k else None
    if k:
        window = torch.cat([window, torch.from_numpy(data[robot_name].actions[40 - k : 40])], dim=1)
    member = torch.arange(rows) % model.n_members if model.n_members > 1 else None
    if member is not None and shuffled:
        member = member[torch.randperm(rows, generator=torch.Generator().manual_seed(3))]
    fast = model.rollout(x0, actions, member, window)
    assert fast.dtype == torch.float32 and fast.shape == (rows, 8, d)
    _assert_stepwise(model, x0, actions, member, window.expand(rows, k, d + 4) if k else None, fast)
    if k:  # one window per row, (R, K, d + 4), as a dataset's windows come
        observed, acted = data[robot_name].observations, data[robot_name].actions
        per_row = torch.stack(
            [
                torch.from_numpy(np.concatenate([observed[i - k : i], acted[i - k : i]], 1))
                for i in 40 + np.arange(rows) % 20
            ]
        )
        _assert_stepwise(model, x0, actions, member, per_row, model.rollout(x0, actions, member, per_row))
    if k:  # no window: each row padded with [x0, its first action], as predict pads
        padded = model.rollout(x0, actions, member, None)[:, 0]
        first = model.predict(
            x0.expand(rows, -1), actions[:, 0], member, pad(x0.expand(rows, -1), actions[:, 0], k)
        )
        step = (first - x0).abs().amax(dim=0)  # float32 rounding, relative to each column's change
        assert ((padded.double() - (first - x0)).abs() <= 1e-4 * step + 1e-12).all()


@pytest.mark.parametrize("by_member", [None, False])  # a CPU's member by member, or a GPU's batched members
def test_offset_free_rollout_on_the_fused_path_equals_the_shifted_model_step_by_step(models, by_member):
    data, fitted = models
    for (robot_name, _, _), model in fitted.items():
        with tiles_of(model, None, by_member):
            _check_offset_free(data, robot_name, model)


def _check_offset_free(data, robot_name, model):
    """The fused rollout with an offset-free correction against `predict` of the shifted model."""
    robot = load_robot(robot_name)
    fast = OffsetFreeDynamics(model, window=5)
    assert isinstance(fast.shifted, HorizonModel)  # the offset rides inside the fused rollout
    change = torch.from_numpy(np.diff(data[robot_name].observations[:6], axis=0)).abs().mean(0)
    fast.estimate.value = 0.1 * change.numpy() * np.sign(np.arange(change.numel()) % 3 - 1.0)
    fast.shifted.refresh()
    reference = LearnedDynamics(OffsetModel(model, fast.estimate))  # float64, through `predict`
    x0 = torch.from_numpy(data[robot_name].observations[40])
    actions = candidates(robot, 20, 8)
    k = model.history
    window = None
    if k:
        rows = [data[robot_name].observations[40 - k : 40], data[robot_name].actions[40 - k : 40]]
        window = torch.from_numpy(np.concatenate(rows, axis=1))
    shifted = fast.with_history(window).trajectories(x0, actions)
    expected = reference.with_history(window).trajectories(x0, actions)
    assert shifted.offsets.dtype == torch.float32  # the fast path, not predict iterated
    unshifted = LearnedDynamics(model).with_history(window).trajectories(x0, actions)
    assert (shifted.offsets - unshifted.offsets).abs().max() > 0  # the offset moved the prediction
    scale = (expected.states - x0).abs().amax(dim=(0, 1)).clamp(min=1e-12)
    error = float(((shifted.states - expected.states).abs().amax(dim=(0, 1)) / scale).max())
    assert error < 1e-4, (robot_name, model.name, error)


@pytest.mark.parametrize("planner", ["shooting", "random", "cem", "icem", "mppi"])
def test_planners_choose_the_same_plan_on_the_fused_path_as_on_predict(models, planner):
    _, fitted = models
    for (robot_name, _, _), model in fitted.items():
        robot = load_robot(robot_name)
        objective = make_objective("hover", robot, model.variables)
        x0 = torch.zeros(len(model.variables), dtype=torch.float64)
        x0[2] = robot.param("hover_height") - 0.3 * robot.param("hover_bound")
        plans = []
        for dynamics in (LearnedDynamics(model), LearnedDynamics(StepByStep(model))):
            chooser = make_planner(planner, robot, samples=64, horizon=6, seed=3)
            plans.append([chooser.plan(dynamics.with_history(None), objective, x0) for _ in range(3)])
        for fast, reference in zip(*plans):  # three decisions: warm starts carry the plan along
            assert fast.cost == pytest.approx(reference.cost, rel=1e-4)
            if planner == "mppi":  # a cost-weighted mean: float32 costs move its weights by ~1e-5,
                # so its actions, and the states they lead to, differ by more than rounding
                torch.testing.assert_close(fast.actions, reference.actions, rtol=1e-4, atol=0)
                scale = (reference.states - x0).abs().amax(dim=0).clamp(min=1e-12)
                error = float(((fast.states - reference.states).abs().amax(dim=0) / scale).max())
                assert error < 1e-2, (model.name, error)
                continue
            assert torch.equal(fast.actions, reference.actions)  # the same candidates, the same choice
            # float32 rounding of the network's sums, not of the (often tiny) change of a column: a
            # linear skip over a history window weighs near-equal slots with near-opposite weights, its
            # large terms cancel, and the bound (from those terms) says how much that may cost
            bound = _float32_bound(model, x0, reference.actions)
            error = (fast.states - reference.states).abs()
            assert bool((error <= bound).all()), (model.name, float((error / bound).max()))


def test_float32_offsets_resolve_the_ionocraft_steps_that_float32_states_lose(models):
    data, fitted = models
    model = fitted[("ionocraft", "mlp", ("invariant_inputs",))]
    x0 = torch.from_numpy(data["ionocraft"].observations[10])
    assert x0[2] > 0.4  # near the hover height, where float32 spacing is 3e-8 m
    nudge = torch.linspace(-1, 1, 9, dtype=torch.float64)[:, None, None] * 1e-8  # 10 nN apart
    actions = torch.tensor(IONOCRAFT.hover_thrust) + nudge.expand(9, 5, 4)
    fast = LearnedDynamics(model).trajectories(x0, actions)
    exact = LearnedDynamics(StepByStep(model)).trajectories(x0, actions).states
    z, horizon, d = 2, actions.shape[1], exact.shape[-1]
    eps32 = torch.finfo(torch.float32).eps
    spread = exact[:, -1, z] - exact[4, -1, z]  # how far the candidates' altitudes are apart
    assert 0 < float(spread.abs().max()) < eps32 * float(x0[z])  # below float32 spacing at x0
    # each step rounds the float32 carry e_t (eps/2 |e|) and the change, a float32 sum of the hidden
    # units' terms (about |e| per step at most: 0.4-1.7 of T eps |e| over 12 trainings): 4 T eps |e_T|
    offset_rounding = 4 * horizon * eps32 * float((exact[:, -1, z] - x0[z]).abs().max())
    error = (fast.states[:, -1, z] - fast.states[4, -1, z] - spread).abs().max()
    assert float(error) < 2 * offset_rounding  # the two candidates' roundings add
    lost = exact[:, -1, z].float() - exact[4, -1, z].float()  # absolute float32 states round them away
    assert float((lost.double() - spread).abs().max()) > 0.2 * float(spread.abs().max()) > 2 * offset_rounding
    objective = make_objective("hover", IONOCRAFT, model.variables)
    cost = objective.relative_cost(fast.origin, fast.offsets, actions)
    # the cost moves by grad J . (state error), plus its own float32 sums over T d offset terms
    # (gamma_n bound: n eps sum |w e (2 s + e)|, which is n eps |grad J| |e|)
    states = exact.clone().requires_grad_(True)
    (gradient,) = torch.autograd.grad(objective(states, actions).sum(), states)
    rounding = (fast.states - exact).abs() + horizon * d * eps32 * (exact - x0).abs()
    bound = (gradient.abs() * rounding).sum(dim=(1, 2))
    reference = objective(exact, actions)
    assert bool(((cost - reference).abs() <= bound).all()), (cost - reference, bound)
    change = reference - reference[4]  # the bound resolves the candidates' differences
    assert float(bound.max()) < 0.1 * float(change.abs().max())


# yaw near pi: every row's offsets may cross the wrap; far from it: none; 2.0 with three rows turning
# 1.5 rad more: only those rows wrap (the correction runs over them alone)
@pytest.mark.parametrize("yaw, turning", [(3.1, ()), (0.2, ()), (2.0, (3, 17, 25))])
def test_relative_cost_equals_the_objective_on_absolute_states(yaw, turning):
    rng = np.random.default_rng(1)
    for robot, objective_name in ((CRAZYFLIE, "hover"), (IONOCRAFT, "hover"), (CRAZYFLIE, "fly-out")):
        objective = make_objective(objective_name, robot, None)
        x0 = torch.from_numpy(rng.standard_normal(12)) * 0.1
        x0[8] = yaw
        offsets = torch.from_numpy(0.1 * rng.standard_normal((30, 7, 12)))
        offsets[list(turning), 3:, 8] += 1.5
        actions = candidates(robot, 30, 7)
        step_major = offsets.permute(1, 2, 0).contiguous().permute(2, 0, 1)  # as the fused rollout lays them
        torch.testing.assert_close(
            objective.relative_cost(x0, step_major, actions),
            objective.relative_cost(x0, offsets, actions),
            rtol=1e-12,
            atol=0,
        )
        held = actions[:, :1].expand(30, 7, 4)  # Algorithm 1's candidates: one action over the horizon
        torch.testing.assert_close(
            objective.relative_cost(x0, offsets, held),
            objective.relative_cost(x0, offsets, held.contiguous()),
            rtol=1e-12,
            atol=0,
        )
        states = (x0 + offsets).clone()
        states[..., 6:9] = (states[..., 6:9] + np.pi) % (2 * np.pi) - np.pi
        expected = objective(states, actions)
        torch.testing.assert_close(
            objective.relative_cost(x0, offsets, actions), expected, rtol=1e-10, atol=0
        )
        single = objective.relative_cost(x0, offsets.float(), actions)
        torch.testing.assert_close(single, expected, rtol=1e-5, atol=1e-12)
        averaged = objective.relative_cost(x0, offsets, actions[::3], particles=3)
        by_hand = torch.stack(
            [objective(states[3 * i : 3 * i + 3], actions[3 * i].expand(3, 7, 4)).mean() for i in range(10)]
        )
        torch.testing.assert_close(averaged, by_hand, rtol=1e-10, atol=0)


@pytest.mark.parametrize("yaw", [3.1, 0.2])
def test_relative_cost_does_not_depend_on_the_order_of_the_state_columns(yaw):
    """Angles apart from each other (indexed by a list, not a slice) are wrapped and costed alike."""
    from mjlearn.robots.state import STATE_NAMES

    order = [6, 0, 1, 7, 2, 3, 4, 5, 8, 9, 10, 11]  # roll, x, y, pitch, ...: no two angles adjacent
    rng = np.random.default_rng(2)
    x0 = torch.from_numpy(rng.standard_normal(12)) * 0.1
    x0[8] = yaw
    offsets = torch.from_numpy(0.1 * rng.standard_normal((30, 7, 12))).float()
    actions = candidates(CRAZYFLIE, 30, 7)
    in_order = make_objective("hover", CRAZYFLIE, STATE_NAMES)
    reordered = make_objective("hover", CRAZYFLIE, [STATE_NAMES[i] for i in order])
    torch.testing.assert_close(
        reordered.relative_cost(x0[order], offsets[..., order], actions),
        in_order.relative_cost(x0, offsets, actions),
        rtol=1e-6,
        atol=0,
    )


def test_a_diverged_candidate_leaves_the_others_costs_wrapped_as_before():
    objective = make_objective("hover", CRAZYFLIE, None)
    x0 = torch.zeros(12, dtype=torch.float64)
    x0[8] = 3.1  # yaw near pi: the healthy candidates' offsets cross the wrap
    offsets = torch.full((5, 4, 12), 0.2, dtype=torch.float64)
    actions = candidates(CRAZYFLIE, 5, 4)
    healthy = objective.relative_cost(x0, offsets, actions)
    offsets[0, 2] = math.nan  # one candidate's prediction diverged
    cost = objective.relative_cost(x0, offsets, actions)
    assert math.isnan(float(cost[0]))
    torch.testing.assert_close(cost[1:], healthy[1:], rtol=1e-12, atol=0)


def test_an_origin_may_be_a_scalar_and_a_nan_origin_makes_every_cost_nan():
    objective = make_objective("hover", CRAZYFLIE, None)
    states = torch.zeros(6, 5, 12, dtype=torch.float64)
    states[..., 8] = torch.linspace(3.0, 3.3, 5)  # absolute yaw crossing pi, as the oracle passes them
    actions = candidates(CRAZYFLIE, 6, 5)
    expected = objective.relative_cost(torch.zeros(12, dtype=torch.float64), states, actions)
    for origin in (0.0, torch.tensor(0.0, dtype=torch.float64), np.zeros(12)):
        torch.testing.assert_close(
            objective.relative_cost(origin, states, actions), expected, rtol=1e-12, atol=0
        )
    nan_origin = torch.zeros(12, dtype=torch.float64)
    nan_origin[7] = math.nan
    assert torch.isnan(objective.relative_cost(nan_origin, states, actions)).all()
    with pytest.raises(ConfigError, match=r"origin must be \(12,\)"):
        objective.relative_cost(torch.zeros(11, dtype=torch.float64), states, actions)


def test_correlated_noise_is_the_ar1_recursion_drawn_in_one_call():
    planner = make_planner("random", CRAZYFLIE, samples=7, horizon=9, correlation=0.8, seed=4)
    noise = planner.noise(7, 9).clone()
    white = torch.randn(7, 9, 4, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    for t in range(1, 9):
        white[:, t] = 0.8 * white[:, t - 1] + 0.6 * white[:, t]
    assert noise.dtype == torch.float32
    torch.testing.assert_close(noise.double(), white, rtol=0, atol=1e-5)  # float32 rounding


@pytest.mark.parametrize("particles", [1, 3])
def test_candidate_states_average_particles_for_any_index(particles):
    """Indexed like the (N, T, d) states averaged over each candidate's particles, whatever the index."""
    from mjlearn.mpc.planners.base import CandidateStates

    offsets = torch.from_numpy(np.random.default_rng(3).standard_normal((4 * particles, 5, 2)))
    origin = torch.tensor([0.5, -1.0], dtype=torch.float64)
    states = CandidateStates(offsets, origin, (), particles=particles)
    averaged = offsets.view(4, particles, 5, 2).mean(dim=1) + origin
    assert states.shape == (4, 5, 2)
    picks = [0, -1, slice(1, 3), torch.tensor([2]), torch.tensor([True, False, True, False])]
    picks += [(slice(None), 0), (Ellipsis, 0), (0, 3), Ellipsis, (None, 1)]
    for index in picks:
        # a mean of `particles` offsets plus the origin, summed in any order: Higham's bound
        atol = sum_rounding(particles * offsets.abs().max().item() + origin.abs().max().item(), particles + 1)
        torch.testing.assert_close(states[index], averaged[index], rtol=0, atol=atol)


def test_ensemble_variance_on_the_fused_path_equals_it_on_predict(models):
    """TS-inf with one particle per member (every member's rollout) keeps the particles' variance."""
    data, fitted = models
    model = fitted[("crazyflie", "ensemble", ("linear_skip", "layers"))]
    x0, actions = torch.from_numpy(data["crazyflie"].observations[40]), candidates(CRAZYFLIE, 12, 5)
    fast = LearnedDynamics(model, variance=True).trajectories(x0, actions)
    reference = LearnedDynamics(StepByStep(model), variance=True).trajectories(x0, actions)
    assert fast.offsets.dtype == torch.float32  # the fused path
    scale = reference.variance.amax(dim=(0, 1)).clamp(min=1e-20)
    assert float(((fast.variance - reference.variance).abs().amax(dim=(0, 1)) / scale).max()) < 1e-3


def test_ensemble_rollout_needs_a_member_per_row_and_even_members(models):
    _, fitted = models
    model = fitted[("crazyflie", "ensemble", ("history", "layers"))]
    x0, actions = torch.zeros(12, dtype=torch.float64), candidates(CRAZYFLIE, 10, 3)
    with pytest.raises(ConfigError, match="member per row"):
        model.rollout(x0, actions)
    with pytest.raises(ConfigError, match="same number of rows"):
        model.rollout(x0, actions, torch.zeros(10, dtype=torch.long))
    with pytest.raises(ConfigError, match="x0"):
        model.rollout(torch.zeros(5), actions, torch.arange(10) % 5)
    with pytest.raises(ConfigError, match="not both"):
        model.rollout(x0, actions, torch.arange(10) % 5, every_member=True)
    window = torch.zeros(4, 1, 16, dtype=torch.float64)  # a window per row, for 4 rows of 10
    for members in ({"member": torch.arange(10) % 5}, {"every_member": True}):
        with pytest.raises(ConfigError, match="needs 10 rows"):
            model.rollout(x0, actions, window=window, **members)


@pytest.mark.parametrize("per_row_window", [False, True])
def test_every_member_rollout_is_each_row_repeated_once_per_member(models, per_row_window):
    """TS-inf with one particle per member: every row through each member equals E copies of each row
    spread over the members (row r's member e at r E + e), to the bit."""
    data, fitted = models
    observed, acted = data["crazyflie"].observations, data["crazyflie"].actions
    for key in (("history", "layers"), ("linear_skip", "layers")):
        model = fitted[("crazyflie", "ensemble", key)]
        members, k = model.n_members, model.history
        x0, actions = torch.from_numpy(observed[40]), candidates(CRAZYFLIE, 12, 5)
        window = None
        if k:
            rows = [np.concatenate([observed[i - k : i], acted[i - k : i]], 1) for i in range(40, 52)]
            window = torch.from_numpy(np.stack(rows) if per_row_window else rows[0])
        each = model.rollout(x0, actions, window=window, every_member=True)
        repeated_window = window
        if window is not None and window.dim() == 3:
            repeated_window = window.repeat_interleave(members, dim=0)
        spread = model.rollout(
            x0,
            actions.repeat_interleave(members, dim=0),
            torch.arange(12 * members) % members,
            repeated_window,
        )
        assert each.shape == (12 * members, 5, 12)
        assert torch.equal(each, spread)
        for interleaved in (each, spread):  # step-major, as one block's: (T, d, R) in memory
            assert interleaved.permute(1, 2, 0).is_contiguous()
        assert (each[0::members] - each[1::members]).abs().max() > 0  # the members do differ


@pytest.mark.parametrize("correlation", [0.0, 0.8])
@pytest.mark.parametrize("robot_name", ["ionocraft", "crazyflie"])
def test_float32_candidates_are_the_float64_draws_to_rounding_and_choose_the_same_plan(
    models, robot_name, correlation
):
    """Candidates drawn, filtered, scaled and clamped in float32 against the float64 pipeline they
    replace (torch.randn, the AR(1) recursion, hover + sigma z, clamped): equal to a thrust's float32
    rounding, inside the actuator range, and scored on a fitted model the same candidate is chosen."""
    robot = load_robot(robot_name)
    n, horizon = 1000, 10
    planner = make_planner("random", robot, samples=n, horizon=horizon, correlation=correlation, seed=5)
    drawn = planner.sample(planner.hover, planner.sigma, n, horizon).double()
    white = torch.randn(n, horizon, 4, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    for t in range(1, horizon):
        white[:, t] = correlation * white[:, t - 1] + math.sqrt(1 - correlation**2) * white[:, t]
    reference = torch.clamp(planner.hover + planner.sigma * white, planner.low, planner.high)
    ulp = float(torch.finfo(torch.float32).eps * planner.high.max())
    torch.testing.assert_close(drawn, reference, rtol=0, atol=2 * ulp + 1e-5 * float(planner.sigma.max()))
    assert bool(((drawn >= planner.low) & (drawn <= planner.high)).all())
    if robot_name == "ionocraft":  # its hover + 2 sigma is the top of its range: the clamp is exercised
        assert bool((drawn == planner.high32.double()).any())
    _, fitted = models
    model = next(m for (r, name, _), m in fitted.items() if r == robot_name and name == "mlp")
    objective = make_objective("hover", robot, model.variables)
    x0 = torch.zeros(len(model.variables), dtype=torch.float64)
    x0[2] = robot.param("hover_height") - 0.3 * robot.param("hover_bound")
    dynamics = LearnedDynamics(model)
    costs = [planner.score(dynamics, objective, x0, actions)[0] for actions in (drawn.float(), reference)]
    assert int(torch.argmin(costs[0])) == int(torch.argmin(costs[1]))
    torch.testing.assert_close(costs[0], costs[1], rtol=1e-4, atol=0)


@pytest.mark.parametrize("n", [4, 16, 40, 4000, 4004, 40_004])
def test_planner_noise_is_torch_randn_to_float32_rounding_and_leaves_the_generator_where_it_would(n):
    drawn, expected = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    gaussian = Gaussian(n)
    for _ in range(2):  # twice: the kept buffers are refilled
        normals = gaussian.draw(drawn)
        assert normals.dtype == torch.float32
        reference = torch.randn(n, generator=expected, dtype=torch.float64)
        # float32's rounding of |z| <= 6 (a few ulps at most), where another stream's would be O(1)
        torch.testing.assert_close(normals.double(), reference, rtol=0, atol=1e-5)
    assert torch.equal(torch.rand(5, generator=drawn), torch.rand(5, generator=expected))
