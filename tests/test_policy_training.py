"""Training policies on a learned model: DAgger's aggregate grows as planned, a bptt step lowers the
model-predicted cost, and gradients through the model are the model's own derivatives."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)

from mjlearn.controllers.policy import Policy
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.models import make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.policies import BPTTConfig, DistillConfig, policy_configs
from mjlearn.policies.bptt import predicted_cost, train_bptt
from mjlearn.policies.dagger import distill
from mjlearn.policies.starts import StartSampler
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.suite.objectives import make_objective

CRAZYFLIE = load_robot("crazyflie")
TARGET = (0.0, 0.0, CRAZYFLIE.param("hover_height"))


@pytest.fixture(scope="module")
def fitted():
    data = flight("crazyflie", episodes=8, steps=100)
    model = make_model("lstsq", robot="crazyflie", variables=data.variables)
    model.fit(data)
    return data, model


def _policy(data) -> tuple[Policy, StartSampler]:
    starts = StartSampler(CRAZYFLIE, "hover", STATE_NAMES, data, seed=0)
    policy = Policy(CRAZYFLIE, STATE_NAMES, target=TARGET)
    policy.normalise_on(starts.sample(1024))
    return policy, starts


def test_dagger_labels_the_planned_number_of_states_each_round(fitted):
    data, model = fitted
    policy, starts = _policy(data)
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)

    def expert(slot: int) -> MPCController:
        planner = make_planner("random", CRAZYFLIE, samples=40, horizon=6, seed=slot)
        return MPCController(CRAZYFLIE, LearnedDynamics(model), planner, objective)

    config = DistillConfig(rounds=3, rollouts=3, rollout_steps=7, steps=40, escape_std=3.0, validation=0.34)
    history = distill(policy, model, expert, starts, config, torch.Generator().manual_seed(0))
    assert config.labels_per_round == 21
    assert [r["labels"] for r in history["rounds"]] == [21, 42, 63]
    assert [r["held_out"] for r in history["rounds"]] == [7, 14, 21]  # one whole rollout of three
    assert history["labels"] == 63
    assert all(np.isfinite(r["loss"]) for r in history["rounds"])


def test_a_bptt_step_decreases_the_model_predicted_cost(fitted):
    data, model = fitted
    policy, starts = _policy(data)
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES, target=TARGET)
    batch = starts.sample(64)

    class Fixed:  # the same starts at every step, so the cost before and after is comparable
        def sample(self, n: int) -> np.ndarray:
            return batch

    def cost() -> float:
        with torch.no_grad():
            return float(predicted_cost(policy, model, objective, torch.from_numpy(batch), 20, None).mean())

    before = cost()
    history = train_bptt(policy, model, objective, Fixed(), BPTTConfig(iterations=1, batch_size=64), 20, None)
    after_one = cost()
    train_bptt(policy, model, objective, Fixed(), BPTTConfig(iterations=20, batch_size=64, lr=3e-3), 20, None)
    assert after_one < before
    assert cost() < 0.8 * before
    assert history["cost_first"] == pytest.approx(1.0)


def test_gradients_through_the_model_are_its_derivatives(fitted):
    _, model = fitted
    x = torch.zeros(3, 12, dtype=torch.float64)
    x[:, 2] = 1.0
    u = torch.tensor(np.tile(CRAZYFLIE.hover_thrust, (3, 1)), requires_grad=True)
    model.predict_differentiable(x, u)[:, 5].sum().backward()  # d vz' / du = B's vz row
    np.testing.assert_allclose(u.grad.numpy(), np.tile(model.B[5].numpy(), (3, 1)), rtol=1e-12)
    assert not model.predict(x, u).requires_grad  # predict itself stays gradient-free


def test_bptt_flies_ensemble_members_and_refuses_what_cannot_be_differentiated(fitted):
    data, _ = fitted
    ensemble = make_model("ensemble", robot="crazyflie", variables=data.variables, members=3, epochs=3)
    ensemble.fit(data)
    policy, starts = _policy(data)
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES, target=TARGET)
    history = train_bptt(
        policy, ensemble, objective, starts, BPTTConfig(iterations=3, batch_size=16), 5, torch.Generator()
    )
    assert history["iterations"] == 3 and np.isfinite(history["cost_last"])
    with pytest.raises(ConfigError, match="differentiable"):
        train_bptt(policy, object(), objective, starts, BPTTConfig(iterations=1), 5, None)


def test_policy_options_are_checked_before_any_work():
    network, trainer = policy_configs("distill", {"rounds": 2, "hidden": 8})
    assert network.hidden == 8 and trainer.rounds == 2
    assert policy_configs("bptt", {"horizon": 12})[1].horizon == 12
    with pytest.raises(ConfigError, match="unknown bptt policy settings \\['rounds'\\]"):
        policy_configs("bptt", {"rounds": 2})
    with pytest.raises(ConfigError, match="rollouts must be a whole number"):
        policy_configs("distill", {"rollouts": 0})
    with pytest.raises(UnknownNameError):
        policy_configs("ppo")


def test_bptt_carries_a_history_window_and_distill_refuses_one():
    data = flight("crazyflie", episodes=8, steps=100)
    model = make_model("lstsq", robot="crazyflie", variables=data.variables, history=2)
    model.fit(data)
    policy, starts = _policy(data)
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES, target=TARGET)
    batch = torch.from_numpy(starts.sample(32))
    with torch.no_grad():
        before = float(predicted_cost(policy, model, objective, batch, 10, None).mean())
    fixed = type("Fixed", (), {"sample": lambda self, n: batch.numpy()})()
    train_bptt(policy, model, objective, fixed, BPTTConfig(iterations=3, batch_size=32), 10, None)
    with torch.no_grad():
        assert float(predicted_cost(policy, model, objective, batch, 10, None).mean()) < before
    with pytest.raises(ConfigError, match="without history"):
        distill(policy, model, lambda slot: None, starts, DistillConfig(), torch.Generator())
