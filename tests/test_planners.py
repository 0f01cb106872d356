"""Planners: Algorithm 1's argmin, CEM/MPPI beating shooting, the oracle matching MuJoCo, configs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from toy_dynamics import DisagreeingEnsemble, LinearModel, double_integrator, integrator

import mjlearn  # noqa: F401
from mjlearn import suite
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.mpc.dynamics import LearnedDynamics, OracleDynamics, Prediction
from mjlearn.mpc.planners import make_planner, planner_config
from mjlearn.mpc.planners.icem import colored_noise
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import BaseCallback, run_episode
from mjlearn.suite.objectives import Objective, make_objective

CRAZYFLIE = load_robot("crazyflie")
HOVER = torch.tensor(CRAZYFLIE.hover_thrust, dtype=torch.float64)


def start(z: float = 1.0) -> torch.Tensor:
    x0 = torch.zeros(12, dtype=torch.float64)
    x0[2] = z
    return x0


class Recording(LearnedDynamics):
    """Model dynamics that keep the candidates they were asked to roll out."""

    def trajectories(self, x0, actions) -> Prediction:
        self.actions = actions.clone()
        return super().trajectories(x0, actions)


def test_shooting_is_algorithm_1_it_returns_the_argmin_of_tiled_random_actions():
    # z' = z + sum(u - hover): from z = 0.9 the best held action is the one whose thrust offset sums to
    # 0.1 / T; the planner must return exactly the candidate a brute-force scoring ranks first.
    horizon = 4
    dynamics = Recording(integrator(CRAZYFLIE))
    objective = Objective.from_terms([("min", "z", 1.0)], STATE_NAMES, {"z": 1.0})
    planner = make_planner("shooting", CRAZYFLIE, samples=64, horizon=horizon, sigma=0.01)
    plan = planner.plan(dynamics, objective, start(0.9))
    candidates = dynamics.actions
    assert candidates.shape == (64, horizon, 4)
    assert torch.equal(candidates, candidates[:, :1].expand(-1, horizon, -1))  # each held over T
    offsets = (candidates[:, 0] - HOVER).sum(1)
    z = 0.9 + offsets[:, None] * torch.arange(1, horizon + 1)
    best = int(torch.argmin(((z - 1.0) ** 2).sum(1)))
    assert torch.equal(plan.actions, candidates[best].double())  # float32 candidates, a float64 plan
    assert plan.cost == pytest.approx(float(((z[best] - 1.0) ** 2).sum()))
    torch.testing.assert_close(plan.states[:, 2], z[best])


@pytest.mark.parametrize("name", ["cem", "mppi"])
def test_cem_and_mppi_lower_the_cost_of_a_quadratic_problem_against_shooting_at_equal_budget(name):
    # A double integrator in z from 10 cm low at rest: a held thrust overshoots or stays short, a
    # sequence (push, then brake) does better; both refiners get the same number of rollouts.
    dynamics = LearnedDynamics(double_integrator(CRAZYFLIE))
    objective = make_objective("paper", CRAZYFLIE, STATE_NAMES)
    costs = {}
    for planner_name, samples, iterations in (("shooting", 300, 1), (name, 100, 3)):
        costs[planner_name] = np.mean(
            [
                make_planner(
                    planner_name,
                    CRAZYFLIE,
                    samples=samples,
                    iterations=iterations,
                    horizon=10,
                    sigma=0.005,
                    elites=10,
                    seed=seed,
                )
                .plan(dynamics, objective, start(0.9))
                .cost
                for seed in range(5)
            ]
        )
    assert costs[name] < 0.8 * costs["shooting"]


class Batches(LearnedDynamics):
    """Model dynamics that keep every batch of candidates they were asked to roll out."""

    def trajectories(self, x0, actions) -> Prediction:
        self.batches.append(actions.clone())
        return super().trajectories(x0, actions)


def test_icem_colored_noise_has_unit_variance_and_grows_smoother_with_beta():
    generator = torch.Generator().manual_seed(0)
    lag_one = {}
    for beta in (0.0, 1.0, 2.0, 3.0):
        noise = colored_noise(20000, 15, beta, generator)
        assert noise.shape == (20000, 15, 4)
        np.testing.assert_allclose(noise.var(dim=0).numpy(), 1.0, atol=0.05)  # every step and actuator
        lag_one[beta] = float((noise[:, 1:] * noise[:, :-1]).mean())
    assert abs(lag_one[0.0]) < 0.02  # white
    assert 0.3 < lag_one[1.0] < lag_one[2.0] < lag_one[3.0] < 1.0


def test_icem_population_decays_keeps_elites_and_shifts_them_into_the_next_decision():
    dynamics = Batches(double_integrator(CRAZYFLIE))
    dynamics.batches = []
    objective = make_objective("paper", CRAZYFLIE, STATE_NAMES)
    planner = make_planner("icem", CRAZYFLIE, samples=100, iterations=3, elites=10, horizon=6, sigma=0.005)
    assert [planner.population(i) for i in range(4)] == [100, 80, 64, 51]  # N / 1.25^i
    assert make_planner("icem", CRAZYFLIE, samples=30, elites=10).population(2) == 20  # >= 2 x elites
    planner.plan(dynamics, objective, start(0.9))
    kept = 3  # ceil(0.3 x 10)
    assert [b.shape[0] for b in dynamics.batches] == [100, 80 + kept, 64 + kept]
    for before, after in zip(dynamics.batches, dynamics.batches[1:]):
        costs = objective(dynamics.trajectories(start(0.9), before).states, before)
        dynamics.batches.pop()
        best = before[torch.argsort(costs)[:kept]]
        torch.testing.assert_close(after[-kept:], best)  # the best elites join the next iteration
    last = dynamics.batches[-1]
    last_best = last[torch.argsort(objective(dynamics.trajectories(start(0.9), last).states, last))[:kept]]
    dynamics.batches.clear()
    planner.plan(dynamics, objective, start(0.9))
    carried = dynamics.batches[0][-kept:]
    torch.testing.assert_close(carried[:, :-1], last_best[:, 1:])  # shifted one step into the next decision
    torch.testing.assert_close(carried[:, -1], last_best[:, -1])
    assert planner.candidates_scored == 100 + 80 + 64 + 2 * kept + 100 + kept + 80 + 64 + 2 * kept
    planner.reset()
    dynamics.batches.clear()
    planner.plan(dynamics, objective, start(0.9))
    assert dynamics.batches[0].shape[0] == 100  # reset forgets the carried elites


def test_icem_lowers_the_cost_of_a_quadratic_problem_against_shooting_with_fewer_rollouts():
    dynamics = LearnedDynamics(double_integrator(CRAZYFLIE))
    objective = make_objective("paper", CRAZYFLIE, STATE_NAMES)
    costs, scored = {}, {}
    for name, overrides in (("shooting", {"samples": 300}), ("icem", {"samples": 100, "iterations": 3})):
        planners = [
            make_planner(name, CRAZYFLIE, horizon=10, sigma=0.005, elites=10, seed=seed, **overrides)
            for seed in range(5)
        ]
        costs[name] = np.mean([p.plan(dynamics, objective, start(0.9)).cost for p in planners])
        scored[name] = planners[0].candidates_scored
    assert scored["icem"] <= scored["shooting"]
    assert costs["icem"] < 0.8 * costs["shooting"]


def test_planners_keep_candidates_inside_the_actuator_range():
    dynamics = Recording(integrator(CRAZYFLIE))
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)
    for name in ("shooting", "random", "cem", "mppi", "icem"):
        make_planner(name, CRAZYFLIE, samples=50, horizon=3, sigma=1.0).plan(dynamics, objective, start())
        assert float(dynamics.actions.min()) >= 0.0
        assert float(dynamics.actions.max()) <= float(CRAZYFLIE.ctrl_high.max())


def test_candidates_are_drawn_around_the_mean_and_sigma_of_each_call():
    planner = make_planner("random", CRAZYFLIE, samples=4000, horizon=3)
    around_hover = planner.sample(planner.hover, planner.sigma, 4000, 3).double()
    mean, sigma = planner.hover * torch.tensor([0.9, 1.0, 1.1, 1.05]), planner.sigma * 2.0
    # the same shape: nothing of the first call is reused
    moved = planner.sample(mean, sigma, 4000, 3).double()
    for samples, centre, spread in ((around_hover, planner.hover, planner.sigma), (moved, mean, sigma)):
        torch.testing.assert_close(
            samples.mean(dim=(0, 1)), centre, rtol=0, atol=float(4 * spread.max() / 100)
        )
        torch.testing.assert_close(samples.std(dim=(0, 1)), spread, rtol=0.05, atol=0)
    planner.sigma = planner.sigma * 3.0  # replaced: its tiled rows are made anew
    torch.testing.assert_close(
        planner.sample(planner.hover, planner.sigma, 4000, 3).double().std(dim=(0, 1)),
        planner.sigma,
        rtol=0.05,
        atol=0,
    )


@pytest.mark.parametrize("name", ["random", "cem", "mppi", "icem"])
def test_a_guide_is_scored_among_the_candidates_and_wins_when_it_is_the_optimum(name):
    # z' = z + sum(u - hover) from 3 cm low: the guide that closes the gap in its first step and then
    # holds hover costs ~0, which no sample 10 uN wide comes near; each planner's plan is the guide
    # (MPPI's average is weighted almost entirely on it, within 0.02 mN).
    horizon = 4
    dynamics = Recording(integrator(CRAZYFLIE))
    objective = Objective.from_terms([("min", "z", 1.0)], STATE_NAMES, {"z": 1.0})
    guide = HOVER.expand(horizon, 4).clone()
    guide[0] += 0.03 / 4
    planner = make_planner(name, CRAZYFLIE, samples=64, horizon=horizon, sigma=1e-5)
    plan = planner.plan(dynamics, objective, start(0.97), guide)
    torch.testing.assert_close(plan.actions, guide, atol=1e-4, rtol=0.0)  # the step is 7.5 mN
    unguided = make_planner(name, CRAZYFLIE, samples=64, horizon=horizon, sigma=1e-5)
    assert unguided.plan(dynamics, objective, start(0.97)).cost > 1e3 * max(plan.cost, 1e-12)


def test_shooting_and_a_misshapen_guide_are_refused():
    dynamics = LearnedDynamics(integrator(CRAZYFLIE))
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)
    with pytest.raises(ConfigError, match="no guide"):
        make_planner("shooting", CRAZYFLIE, samples=8, horizon=3).plan(
            dynamics, objective, start(), HOVER.expand(3, 4)
        )
    with pytest.raises(ConfigError, match=r"guide must be a \(3, 4\)"):
        make_planner("random", CRAZYFLIE, samples=8, horizon=3).plan(
            dynamics, objective, start(), HOVER.expand(5, 4)
        )


def test_warm_start_shifts_the_last_plan_and_reset_forgets_it():
    dynamics = LearnedDynamics(double_integrator(CRAZYFLIE))
    objective = make_objective("paper", CRAZYFLIE, STATE_NAMES)
    planner = make_planner("random", CRAZYFLIE, samples=30, horizon=5, sigma=0.005)
    first = planner.plan(dynamics, objective, start(0.9))
    torch.testing.assert_close(planner.nominal()[:-1], first.actions[1:])
    planner.reset()
    torch.testing.assert_close(planner.nominal(), HOVER.expand(5, 4))
    again = planner.plan(dynamics, objective, start(0.9))
    torch.testing.assert_close(again.actions, first.actions)  # reset reseeds: same episode, same plan


def test_ensemble_particles_ts_inf_and_ts1_and_the_variance_cost():
    model = DisagreeingEnsemble(torch.eye(12), torch.zeros(12, 4), CRAZYFLIE.hover_thrust)
    actions = (HOVER + torch.tensor([0.0, 0.01])[:, None]).unsqueeze(1).expand(2, 3, 4)  # hover, and off it
    for propagation in ("tsinf", "ts1"):
        prediction = LearnedDynamics(model, propagation, particles=8, variance=True).trajectories(
            start(), actions
        )
        assert prediction.states.shape == (16, 3, 12) and prediction.particles == 8
        # members agree at hover exactly: their disagreement is 10 (u - u*), and u - u* is 0.0 there
        assert float(prediction.variance[0].abs().max()) == 0.0
        assert float(prediction.variance[1].max()) > 0.0
    steps = LearnedDynamics(model, "tsinf", particles=8).trajectories(start(), actions).states[8:].diff(dim=1)
    torch.testing.assert_close(steps[:, 0], steps[:, 1])  # TS-inf: a particle keeps its member
    objective = Objective.from_terms([("max", "z", 1.0, 2, 1.0)], STATE_NAMES, {"z": 1.0})  # wants any |dz|
    for weight, expect_hover in ((0.0, False), (1e3, True)):
        planner = make_planner(
            "shooting", CRAZYFLIE, samples=40, horizon=3, sigma=0.01, variance_weight=weight
        )
        plan = planner.plan(LearnedDynamics(model, "tsinf", particles=4, variance=True), objective, start())
        off = abs(float((plan.actions[0] - HOVER).sum()))  # the members disagree in proportion to this
        assert (off < 0.01) == expect_hover, (weight, off)


def test_ensemble_propagation_needs_an_ensemble():
    with pytest.raises(ConfigError, match="ensemble"):
        LearnedDynamics(integrator(CRAZYFLIE), "ts1")


class Play:
    """A controller replaying a fixed action sequence."""

    def __init__(self, actions: np.ndarray):
        self.actions = actions

    def reset(self) -> None:
        self.step = 0

    def act(self, observation) -> np.ndarray:
        self.step += 1
        return self.actions[self.step - 1]


class States(BaseCallback):
    def on_episode_start(self, env, observation) -> None:
        self.states = [observation["state"]]

    def after_control_step(self, transition) -> None:
        self.states.append(transition.next_observation["state"])


@pytest.mark.parametrize("robot_name", ["crazyflie", "ionocraft"])
def test_oracle_prediction_equals_what_mujoco_then_does(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(3)
    actions = robot.hover_thrust + 0.2 * robot.hover_thrust * rng.standard_normal((3, 8, 4))
    actions = np.clip(actions, robot.ctrl_low, robot.ctrl_high)
    flown = []
    for candidate in actions:
        env = suite.load(robot_name, "hover", task_kwargs={"random": 7})
        states = States()
        run_episode(env, Play(candidate), [states], seconds=8 * robot.control_dt)
        flown.append(np.stack(states.states))
    x0 = torch.from_numpy(flown[0][0])
    predicted = OracleDynamics(robot, threads=2).trajectories(x0, torch.from_numpy(actions)).states.numpy()
    np.testing.assert_allclose(predicted, np.stack(flown)[:, 1:], rtol=0, atol=1e-9)


def test_a_coarser_oracle_stays_close_to_the_exact_one():
    robot = load_robot("ionocraft")
    rng = np.random.default_rng(0)
    actions = torch.from_numpy(np.clip(robot.hover_thrust + 25e-6 * rng.standard_normal((4, 20, 4)), 0, None))
    x0 = torch.zeros(12, dtype=torch.float64)
    x0[2], x0[6], x0[9] = 0.5, 0.02, 0.05
    exact = OracleDynamics(robot, threads=2).trajectories(x0, actions).states
    coarse = OracleDynamics(robot, threads=2, physics_steps=1).trajectories(x0, actions).states
    moved = (exact[:, -1] - x0).abs()
    assert float((coarse[:, -1, 0:3] - exact[:, -1, 0:3]).abs().max()) < 0.1 * float(moved[:, 0:3].max())
    assert float((coarse - exact).abs().max()) > 0.0  # it is a different integration, not the same one


def test_make_planner_validates_names_and_values():
    with pytest.raises(UnknownNameError, match="cem"):
        make_planner("cme", CRAZYFLIE)
    for bad in (
        {"horizon": 0},
        {"samples": 0},
        {"sigma": -1.0},
        {"elites": 500, "samples": 100},
        {"temperature": 0.0},
        {"smoothing": 1.0},
        {"samples": 2.5},
        {"colour": 1},
        {"noise_beta": -1.0},
        {"population_decay": 0.5},
        {"keep_elites": 1.5},
    ):
        with pytest.raises(ConfigError):
            make_planner("cem", CRAZYFLIE, **bad)
    with pytest.raises(ConfigError, match="physics_steps"):
        OracleDynamics(CRAZYFLIE, physics_steps=0)
    ionocraft = load_robot("ionocraft")
    assert planner_config("shooting", ionocraft, samples=50, horizon=5).sigma == pytest.approx(
        25e-6
    )  # Table I


class _FirstActions(LinearModel):
    """A model that stays put (x_next = x) and keeps the actions of the first step it is asked about."""

    def __init__(self, hover):
        super().__init__(torch.eye(12), torch.zeros(12, 4), hover)
        self.seen: torch.Tensor | None = None

    def predict(self, x, u, member=None):
        if self.seen is None:
            self.seen = u.clone()
        return super().predict(x, u)


@pytest.mark.parametrize("name", ["shooting", "random", "mppi", "cem", "icem"])
def test_every_planner_scales_its_noise_by_the_robots_command_scale(name):
    # Menagerie's cf2 drives three moments whose commands are ~1e3 x a rotor's newtons: planner noise
    # is sigma newtons-equivalent per actuator (Robot.command_scale), for every planner alike
    robot = load_robot(Path(__file__).parent / "menagerie" / "cf2.xml")
    scale = np.asarray(robot.command_scale)
    room = (np.asarray(robot.ctrl_high) - np.asarray(robot.hover_thrust)) / scale
    sigma = 0.05 * float(room.min())  # well inside the actuator range: clipping leaves the spread alone
    planner = make_planner(name, robot, samples=4000, horizon=3, sigma=sigma, warm_start=False)
    model = _FirstActions(robot.hover_thrust)
    planner.plan(LearnedDynamics(model), make_objective("hover", robot, STATE_NAMES), torch.zeros(12))
    spread = model.seen.std(dim=0).numpy() / (sigma * scale)
    np.testing.assert_allclose(spread, 1.0, rtol=0.1)


def test_float32_bounds_are_the_nearest_float32_numbers_inside_the_float64_range():
    """The clamp of float32 candidates: bounds whose nearest float32 lies outside the range (0.1 rounds
    up, 0.7 down) step one ulp inwards, those that round inside or exactly stay."""
    from mjlearn.mpc.planners.base import _inward

    bounds = torch.tensor([0.1, 0.7, -0.1, 0.25, 0.0], dtype=torch.float64)
    for up in (True, False):  # a lower bound rounds up into the range, an upper one down
        inside = _inward(bounds, up=up)
        assert inside.dtype == torch.float32
        assert bool((inside.double() >= bounds).all() if up else (inside.double() <= bounds).all())
        # the nearest such: one ulp further out is outside (or it is the bound itself)
        outward = torch.nextafter(inside, torch.full_like(inside, -math.inf if up else math.inf))
        exact = inside.double() == bounds
        assert bool((exact | ((outward.double() < bounds) if up else (outward.double() > bounds))).all())
    assert _inward(bounds, up=False)[0] < torch.tensor(0.1, dtype=torch.float32)  # 0.1 rounds up: stepped in
    assert _inward(bounds, up=True)[1] > torch.tensor(0.7, dtype=torch.float32)  # 0.7 rounds down: stepped in
