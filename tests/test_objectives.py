"""Objectives give known values on hand-made trajectories, and refuse what they cannot evaluate."""

from __future__ import annotations

import math

import pytest
import torch

import mjlearn  # noqa: F401
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.suite.objectives import ACTION_NAMES, Objective, Term, hover_weights, make_objective

CRAZYFLIE, IONOCRAFT = load_robot("crazyflie"), load_robot("ionocraft")


def at_target(robot, n: int = 1, horizon: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """States resting at the hover target and hover actions, (n, T, 12) and (n, T, 4)."""
    states = torch.zeros(n, horizon, 12, dtype=torch.float64)
    states[..., 2] = robot.param("hover_height")
    actions = torch.tensor(robot.hover_thrust, dtype=torch.float64).expand(n, horizon, 4).clone()
    return states, actions


def test_hover_is_zero_at_target_and_quadratic_in_position_summed_over_horizon():
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)
    states, actions = at_target(CRAZYFLIE, n=2)
    assert objective(states, actions).tolist() == [0.0, 0.0]
    states[1, :, 0] += 0.1  # 10 cm off in x at each of the 3 steps
    states[1, :, 2] -= 0.2
    assert objective(states, actions)[1].item() == pytest.approx(3 * (0.1**2 + 0.2**2))


def test_hover_terms_use_the_robot_scaled_weights():
    weights = hover_weights(CRAZYFLIE)
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)
    states, actions = at_target(CRAZYFLIE, horizon=1)
    states[0, 0, STATE_NAMES.index("roll")] = 0.2
    states[0, 0, STATE_NAMES.index("vy")] = 0.5
    states[0, 0, STATE_NAMES.index("wx")] = 3.0
    actions[0, 0, 1] += 0.01
    expected = weights.angle * 0.04 + weights.velocity * 0.25 + weights.rate * 9.0 + weights.effort * 1e-4
    assert objective(states, actions).item() == pytest.approx(expected)


def test_weights_follow_the_robot_size():
    big, small = hover_weights(CRAZYFLIE), hover_weights(IONOCRAFT)
    assert small.angle < big.angle and small.velocity < big.velocity and small.rate < big.rate
    assert small.yaw_rate == 0.0 < big.yaw_rate  # the Ionocraft cannot turn its yaw


def test_ionocraft_hover_ignores_yaw_and_yaw_rate():
    objective = make_objective("hover", IONOCRAFT, STATE_NAMES)
    states, actions = at_target(IONOCRAFT)
    states[..., STATE_NAMES.index("yaw")] = 1.0
    states[..., STATE_NAMES.index("wz")] = 5.0
    assert objective(states, actions).item() == 0.0  # exact: zero weights, zero offsets elsewhere


def test_angles_are_wrapped_before_they_are_costed():
    objective = Objective.from_terms([("min", "roll", 1.0)], STATE_NAMES)
    states, actions = at_target(CRAZYFLIE, horizon=1)
    states[0, 0, STATE_NAMES.index("roll")] = 2 * math.pi - 0.1
    assert objective(states, actions).item() == pytest.approx(0.01)


def test_position_offsets_keep_float64_resolution_of_the_ionocraft_step():
    objective = make_objective("hover", IONOCRAFT, STATE_NAMES)
    states, actions = at_target(IONOCRAFT, n=2, horizon=1)
    states[0, 0, 0] += 1e-5
    states[1, 0, 0] += 2e-5
    cost = objective(states, actions)
    assert cost[0].item() == pytest.approx(1e-10) and cost[1].item() == pytest.approx(4e-10)


def test_min_max_norm_and_power_of_user_terms():
    states, actions = at_target(CRAZYFLIE, horizon=1)
    states[0, 0, 0:2] = torch.tensor([3.0, -4.0], dtype=torch.float64)
    target = {"z": CRAZYFLIE.param("hover_height")}
    value = {
        (norm, power): Objective([Term("max", ("x", "y"), 2.0, norm, power)], STATE_NAMES, target)(
            states, actions
        )
        for norm, power in ((2, 1.0), (1, 1.0), (2, 2.0), (2, -1.0))
    }
    assert value[(2, 1.0)].item() == pytest.approx(-10.0)
    assert value[(1, 1.0)].item() == pytest.approx(-14.0)
    assert value[(2, 2.0)].item() == pytest.approx(-50.0)
    assert value[(2, -1.0)].item() == pytest.approx(-0.4)


def test_action_terms_measure_offsets_from_hover():
    objective = make_objective("min:u1+u2:1", CRAZYFLIE, STATE_NAMES)
    states, actions = at_target(CRAZYFLIE, horizon=1)
    assert objective(states, actions).item() == 0.0  # exact: u - u* is 0.0 at hover, whatever the CPU
    actions[0, 0, 0] += 0.02
    assert objective(states, actions).item() == pytest.approx(4e-4)


def test_spec_string_equals_the_same_terms():
    states, actions = at_target(CRAZYFLIE, n=4)
    states += 0.1 * torch.randn(states.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    target = {"z": 1.0}
    spec = Objective.from_spec("min:z:10, max:x+y:1:1:1", STATE_NAMES, target)
    terms = Objective.from_terms([("min", "z", 10), ("max", ("x", "y"), 1, 1, 1.0)], STATE_NAMES, target)
    torch.testing.assert_close(spec(states, actions), terms(states, actions))


def test_fly_out_variants_reward_moving_out_at_height():
    near, _ = at_target(CRAZYFLIE, horizon=2)
    far = near.clone()
    far[..., 0] += 0.5
    climbed = far.clone()
    climbed[..., 2] += 0.3
    _, actions = at_target(CRAZYFLIE, horizon=2)
    for variant in ("a", "b", "c"):
        for norm in (1, 2):
            objective = make_objective("fly-out", CRAZYFLIE, STATE_NAMES, variant=variant, norm=norm)
            cost = [objective(s, actions).item() for s in (near, far, climbed)]
            assert cost[1] < cost[0], (variant, norm)
            assert cost[1] < cost[2], (variant, norm)


def test_objectives_work_on_other_observation_sets_and_name_missing_variables():
    variables = ("z", "roll", "pitch", "vz")
    objective = make_objective("hover", CRAZYFLIE, variables)  # keeps the terms it can evaluate
    states = torch.zeros(1, 2, 4, dtype=torch.float64)
    states[..., 0] = 1.5
    _, actions = at_target(CRAZYFLIE, horizon=2)
    assert objective(states, actions).item() == pytest.approx(2 * 0.25)  # (z - 1)^2 at both steps
    with pytest.raises(ConfigError, match=r"\['x'\]"):
        Objective.from_terms([("max", "x", 1.0)], variables)
    with pytest.raises(ConfigError, match=r"\['x', 'y'\]"):
        make_objective("fly-out", CRAZYFLIE, variables)
    with pytest.raises(ConfigError, match="expects states"):
        objective(torch.zeros(1, 2, 12, dtype=torch.float64), actions)


def test_bad_names_and_values_are_refused():
    with pytest.raises(UnknownNameError, match="hover"):
        make_objective("hoover", CRAZYFLIE, STATE_NAMES)
    with pytest.raises(ConfigError):
        Term("minimise", ("x",))
    with pytest.raises(ConfigError):
        Term("min", ("x",), weight=-1.0)
    with pytest.raises(ConfigError):
        Term("min", ("x",), norm=3)
    with pytest.raises(ConfigError):
        make_objective("fly-out", CRAZYFLIE, STATE_NAMES, variant="d")
    with pytest.raises(ConfigError, match="sense:names"):
        Objective.from_spec("min", STATE_NAMES)
    assert set(ACTION_NAMES) == {"u1", "u2", "u3", "u4"}
