"""Learned policies on a tracking task: the reference in their input, their file, their training."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)
from rounding import EPS

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.policy import Policy, PolicyController
from mjlearn.controllers.policy_file import load_policy, save_policy
from mjlearn.errors import ConfigError
from mjlearn.models import make_model
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics
from mjlearn.mpc.planners import make_planner
from mjlearn.policies import REFERENCE_STEPS, DistillConfig, train_policy
from mjlearn.policies.dagger import distill
from mjlearn.policies.starts import StartSampler
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.suite.objectives import make_objective

CRAZYFLIE = load_robot("crazyflie")
STEPS = (2, 5)


def _track_observation(seed: int = 3) -> dict:
    env = suite.load("crazyflie", "track", task_kwargs={"random": seed, "reference": "circle"})
    return dict(env.reset().observation)


def _policy(steps=STEPS, seed: int = 0) -> Policy:
    """A policy with a random (non-zero) network, so that every feature moves its thrusts."""
    policy = Policy(CRAZYFLIE, STATE_NAMES, seed=seed, reference_steps=steps)
    with torch.no_grad():
        generator = torch.Generator().manual_seed(seed)
        for parameter in policy.parameters():
            parameter.copy_(0.1 * torch.randn(parameter.shape, generator=generator, dtype=torch.float64))
    return policy


def test_tracking_features_are_offsets_from_the_reference_now_and_the_points_ahead_from_the_robot():
    observation = _track_observation()
    x, points = observation["state"], observation["reference"]
    policy, heading = _policy(), STEPS
    features = policy.features
    assert features.names[-6:] == tuple(
        f"ref{k}_{a}" for k in heading for a in ("x_heading", "y_heading", "z")
    )
    yaw = x[8]
    c, s = np.cos(yaw), np.sin(yaw)
    expected_now = x[0:3] - points[0]
    got = features.numpy(x, points)
    rotate = lambda v: np.array([c * v[0] + s * v[1], c * v[1] - s * v[0], v[2]])  # noqa: E731
    scale = 8 * EPS * (np.abs(points).max() + np.abs(x[0:3]).max())
    np.testing.assert_allclose(got[0:3], rotate(expected_now), rtol=0, atol=scale)
    for i, k in enumerate(heading):
        np.testing.assert_allclose(
            got[-6 + 3 * i : -3 + 3 * i or None], rotate(points[k] - x[0:3]), atol=scale
        )
    batch = torch.from_numpy(np.stack([x, x]))
    refs = torch.from_numpy(np.stack([points, points]))
    np.testing.assert_allclose(features.torch(batch, refs).numpy()[0], got, rtol=0, atol=scale)
    np.testing.assert_allclose(features.one(x, points), got, rtol=0, atol=scale)


def test_the_flight_map_is_the_training_map_and_reads_the_reference():
    observation = _track_observation()
    policy = _policy()
    controller = PolicyController(policy, "state")
    flown = controller.act(observation)
    trained = policy.actions(
        torch.from_numpy(observation["state"][None]), torch.from_numpy(observation["reference"][None])
    )
    np.testing.assert_allclose(
        flown, trained.detach().numpy()[0], rtol=0, atol=1e-9 * CRAZYFLIE.ctrl_high.max()
    )
    moved = {**observation, "reference": observation["reference"] + np.array([0.05, 0.0, 0.0])}
    assert not np.allclose(controller.act(moved), flown)  # the reference is an input


def test_a_policy_refuses_a_task_it_was_not_trained_for():
    observation = _track_observation()
    hover = {"state": observation["state"]}
    with pytest.raises(ConfigError, match="fly it on --task track"):
        PolicyController(_policy(), "state").act(hover)
    with pytest.raises(ConfigError, match="train one on the task"):
        PolicyController(_policy(steps=()), "state").act(observation)
    with pytest.raises(ConfigError, match="reads the reference 40 steps ahead"):
        _policy(steps=(40,)).features.numpy(observation["state"], observation["reference"])
    with pytest.raises(ConfigError, match="increasing whole numbers"):
        Policy(CRAZYFLIE, STATE_NAMES, reference_steps=(5, 2))
    with pytest.raises(ConfigError, match="needs the position"):
        Policy(CRAZYFLIE, STATE_NAMES[3:], reference_steps=(5,))


def test_the_policy_file_records_the_reference_steps_and_reloads_bit_identically(tmp_path):
    observation = _track_observation()
    policy = _policy()
    loaded = load_policy(save_policy(policy, tmp_path / "policy.pt"), CRAZYFLIE)
    assert loaded.reference_steps == STEPS and loaded.describe()["reference_steps"] == list(STEPS)
    a = PolicyController(policy, "state").act(observation)
    assert np.array_equal(PolicyController(loaded, "state").act(observation), a)
    hover = load_policy(save_policy(_policy(steps=()), tmp_path / "hover.pt"), CRAZYFLIE)
    assert hover.reference_steps == ()


def test_starts_along_the_reference_sit_near_its_point_at_their_time():
    starts = StartSampler(CRAZYFLIE, "track", STATE_NAMES, None, seed=1)
    x, times = starts.sample_along(64)
    assert starts.tracking and np.all((times >= 0) & (times <= CRAZYFLIE.param("episode_seconds")))
    reference = starts.reference(times)
    assert reference.shape == (64, starts.task.points + 1, 3)
    np.testing.assert_array_equal(reference[:, 0], starts.task.reference.position(times))
    assert np.linalg.norm(x[:, 0:3] - reference[:, 0], axis=1).max() <= CRAZYFLIE.param("hover_bound")
    with pytest.raises(ConfigError, match="need a tracking task"):
        StartSampler(CRAZYFLIE, "hover", STATE_NAMES, None).sample_along(1)


@pytest.fixture(scope="module")
def fitted():
    data = flight("crazyflie", episodes=8, steps=100)
    model = make_model("lstsq", robot="crazyflie", variables=data.variables)
    model.fit(data)
    return data, model


def test_dagger_on_a_track_task_labels_along_the_reference(fitted):
    data, model = fitted
    objective = make_objective("hover", CRAZYFLIE, STATE_NAMES)

    def expert(slot: int) -> MPCController:
        planner = make_planner("random", CRAZYFLIE, samples=40, horizon=6, seed=slot)
        return MPCController(CRAZYFLIE, LearnedDynamics(model), planner, objective)

    common = dict(robot=CRAZYFLIE, model=model, data=data, objective=objective, expert=expert)
    common.update(mpc_horizon=6, observation="full", target=CRAZYFLIE.hover_position)
    options = {"rounds": 2, "rollouts": 2, "rollout_steps": 5, "steps": 20, "validation": 0.5}
    policy = train_policy("distill", task="track", options=options, **common)
    assert policy.reference_steps == REFERENCE_STEPS
    assert [r["labels"] for r in policy.training["rounds"]] == [10, 20]
    with pytest.raises(ConfigError, match="use --controller distill"):
        train_policy("bptt", task="track", options={}, **common)
    hover = train_policy("distill", task="hover", options=options, **common)
    assert hover.reference_steps == ()
    starts = StartSampler(CRAZYFLIE, "track", STATE_NAMES, data, seed=0)
    config = DistillConfig(rounds=1, rollouts=2, rollout_steps=4, steps=5)
    history = distill(policy, model, expert, starts, config, torch.Generator().manual_seed(0))
    assert history["labels"] == 8 and np.isfinite(history["final_loss"])


@pytest.mark.slow
def test_a_distilled_policy_trained_on_the_circle_flies_it_within_half_the_feedback_only_error(tmp_path):
    """Trained in the MLP model of 30 s of hover exploration (DAgger cut to 2 rounds of 4 x 250 labels
    by an MPC of 200 samples), the policy flies the true Crazyflie's circle: settled (after the ramp
    and a second), its RMS distance from the reference is within half of what a position loop of the
    position PID's bandwidth without feedforward would leave, as test_tracking asks of the PID and LQR."""
    from test_tracking import feedback_only_error

    from mjlearn.data import Dataset
    from mjlearn.sim.recorder import recorded_reference

    argv = ["run", "--robot", "crazyflie", "--task", "track", "--task-option", "reference=circle"]
    argv += ["--controller", "distill", "--model", "mlp", "--seconds", "6", "--eval-episodes", "1"]
    for option in ("rounds=2", "rollout_steps=250", "expert_samples=200"):
        argv += ["--policy-option", option]
    assert main([*argv, "--seed", "1", "--no-video", "--out", str(tmp_path)]) == 0
    flight = Dataset.load(tmp_path / "flight.npz")
    error = np.linalg.norm(recorded_reference(flight, 0)[:, 0], axis=1)
    circle = suite.load("crazyflie", "track", task_kwargs={"reference": "circle"}).task.reference
    times = CRAZYFLIE.control_dt * np.arange(len(error))
    settled = times >= circle.period / 4 + 1.0
    assert flight.n_transitions == round(6.0 / CRAZYFLIE.control_dt)  # it flew the whole time
    assert np.sqrt(np.mean(error[settled] ** 2)) <= 0.5 * feedback_only_error(CRAZYFLIE, circle)
    saved = load_policy(tmp_path / "policy.pt")
    assert saved.reference_steps == REFERENCE_STEPS
