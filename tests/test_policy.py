"""Learned policies: the network imitates a known linear controller, its flight path matches its
training path, it is heading-invariant, and its file reloads bit-identically and refuses misfits."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401  (fixture)
from rounding import sum_rounding

from mjlearn.controllers.policy import Policy, PolicyConfig, PolicyController
from mjlearn.controllers.policy_file import load_policy, save_policy
from mjlearn.controllers.registry import make_controller
from mjlearn.errors import ConfigError, PolicyFileError
from mjlearn.models import make_model
from mjlearn.policies.imitation import fit_policy
from mjlearn.policies.starts import StartSampler
from mjlearn.robots import MODELS_XML, load_robot
from mjlearn.robots.state import ANGLE_NAMES, STATE_NAMES, wrap_angle

CRAZYFLIE = load_robot("crazyflie")
IONOCRAFT = load_robot("ionocraft")


def lqr_gain(
    a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, iterations: int = 3000
) -> np.ndarray:
    """Discrete-time LQR gain K (u = -K x) by iterating the Riccati equation to its fixed point."""
    p = q.copy()
    for _ in range(iterations):
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ k)
    return k


def lqr_on_lstsq(robot, data):
    """u = hover - K (x - x*) for the lstsq model's (I + A, B) around the hover point."""
    model = make_model("lstsq", robot=robot.name, variables=data.variables)
    model.fit(data)
    a = np.eye(12) + model.A.numpy()
    b = model.B.numpy()
    q = np.diag([1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01, 1e-4, 1e-4, 1e-4])
    k = lqr_gain(a, b, q, np.eye(4) * 10.0)
    reference = np.zeros(12)
    reference[2] = robot.param("hover_height")
    angles = [STATE_NAMES.index(n) for n in ANGLE_NAMES]

    def control(x: np.ndarray) -> np.ndarray:
        offset = x - reference
        offset[:, angles] = wrap_angle(offset[:, angles])
        return robot.hover_thrust - offset @ k.T

    return control


def test_the_policy_imitates_lqr_on_the_lstsq_model_tightly():
    data = flight("crazyflie", episodes=8, steps=100)
    lqr = lqr_on_lstsq(CRAZYFLIE, data)
    starts = StartSampler(CRAZYFLIE, "hover", STATE_NAMES, None, seed=0)  # the task's starts, near hover
    train, test = starts.sample(4000), starts.sample(1000)
    policy = Policy(CRAZYFLIE, STATE_NAMES, PolicyConfig(heading_frame=False))
    policy.normalise_on(train)
    generator = torch.Generator().manual_seed(0)
    loss = fit_policy(policy, train, lqr(train), steps=4000, batch_size=256, lr=3e-3, generator=generator)[
        "loss"
    ]
    with torch.no_grad():
        predicted = policy.raw_actions(torch.from_numpy(test)).numpy()
    labels = lqr(test)
    spread = np.sqrt(np.mean((labels - CRAZYFLIE.hover_thrust) ** 2))
    error = np.sqrt(np.mean((predicted - labels) ** 2))
    assert spread > 0.1 * CRAZYFLIE.param("exploration_sigma")  # the controller really acts
    assert error < 0.01 * spread, (error, spread, loss)


def test_the_flight_path_evaluates_the_training_map():
    policy = _trained(IONOCRAFT)
    states = StartSampler(IONOCRAFT, "hover", STATE_NAMES, None, seed=3).sample(200)
    states[:, 8] = np.linspace(-np.pi, np.pi, 200)  # every heading, across the wrap
    controller = PolicyController(policy)
    flown = np.stack([controller.act({"state": x}) for x in states])
    with torch.no_grad():
        trained = policy.actions(torch.from_numpy(states)).numpy()
    np.testing.assert_allclose(flown, trained, rtol=0, atol=1e-12 * IONOCRAFT.ctrl_high.max())
    assert np.ptp(flown, axis=0).min() > 0  # the actions depend on the state
    features = policy.features  # the batched numpy features (normalisation, escapes) agree too
    batched = features.numpy(states)
    # numpy's and torch's trig and sums may each round differently: a few eps of the features
    atol = sum_rounding(batched, terms=8)
    np.testing.assert_allclose(batched, features.torch(torch.from_numpy(states)).numpy(), rtol=0, atol=atol)
    np.testing.assert_allclose(np.stack([features.one(x) for x in states]), batched, rtol=0, atol=atol)


def test_heading_frame_features_make_the_policy_heading_invariant():
    policy = _trained(IONOCRAFT)
    controller = PolicyController(policy)
    rng = np.random.default_rng(0)
    target = np.array([0.0, 0.0, IONOCRAFT.param("hover_height")])
    for _ in range(20):
        x = StartSampler(IONOCRAFT, "hover", STATE_NAMES, None, seed=int(rng.integers(1000))).sample(1)[0]
        turn = rng.uniform(-np.pi, np.pi)
        turned = x.copy()
        c, s = np.cos(turn), np.sin(turn)
        offset = x[0:2] - target[0:2]
        turned[0:2] = target[0:2] + np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])
        turned[8] = wrap_angle(x[8] + turn)
        # the yaw rotation rounds the features by a few eps, which the network carries to the thrusts:
        # 1e-10 of the thrust range is far above that and far below a heading-dependent policy's change
        np.testing.assert_allclose(
            controller.act({"state": turned}),
            controller.act({"state": x}),
            rtol=0,
            atol=1e-10 * IONOCRAFT.ctrl_high.max(),
        )
    assert "yaw" not in policy.features.names  # the Ionocraft cannot turn it: the policy ignores it
    assert "yaw" in Policy(CRAZYFLIE, STATE_NAMES).features.names


def test_a_saved_policy_reloads_bit_identically(tmp_path):
    policy = _trained(CRAZYFLIE)
    policy.training = {"seconds": 1.5, "rounds": [{"round": 0, "labels": 10}]}
    path = save_policy(policy, tmp_path / "policy.pt")
    loaded = load_policy(path, robot=CRAZYFLIE, variables=STATE_NAMES)
    for (name, a), (_, b) in zip(policy.network.state_dict().items(), loaded.network.state_dict().items()):
        assert torch.equal(a, b), name
    states = StartSampler(CRAZYFLIE, "hover", STATE_NAMES, None, seed=1).sample(50)
    one, two = PolicyController(policy), PolicyController(loaded)
    assert all(np.array_equal(one.act({"state": x}), two.act({"state": x})) for x in states)
    assert loaded.training == policy.training and loaded.kind == policy.kind
    from_registry = make_controller("policy", CRAZYFLIE, path=path)
    assert np.array_equal(from_registry.act({"measured": states[0]}), one.act({"state": states[0]}))


def test_a_saved_policy_refuses_another_robot_observation_set_or_mjcf(tmp_path):
    path = save_policy(_trained(CRAZYFLIE), tmp_path / "policy.pt")
    with pytest.raises(PolicyFileError, match="trained for robot 'crazyflie', not 'ionocraft'"):
        load_policy(path, robot="ionocraft")
    with pytest.raises(PolicyFileError, match="trained on observations"):
        load_policy(path, variables=("z", "vz", "roll", "pitch"))
    with pytest.raises(PolicyFileError, match="trained for robot"):
        make_controller("policy", IONOCRAFT, path=path)
    # the same robot name, its MJCF edited after training
    shutil.copytree(MODELS_XML, tmp_path / "xml")
    xml = tmp_path / "xml" / "crazyflie.xml"
    copy = load_robot(xml)
    edited = save_policy(_trained(copy), tmp_path / "edited.pt")
    load_policy(edited, robot=xml)  # as trained: fine
    xml.write_text(xml.read_text().replace("<mujoco", "<!-- edited -->\n<mujoco", 1))
    with pytest.raises(PolicyFileError, match="another version of crazyflie.xml"):
        load_policy(edited, robot=xml)


def test_bad_policy_files_are_refused(tmp_path):
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy(tmp_path / "missing.pt")
    path = save_policy(_trained(CRAZYFLIE), tmp_path / "policy.pt")
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:200])
    with pytest.raises(PolicyFileError, match="not a readable mjlearn policy"):
        load_policy(tmp_path / "cut.pt")
    model = make_model("lstsq", robot="crazyflie", variables=STATE_NAMES)
    model.fit(flight("crazyflie", episodes=2, steps=20))
    with pytest.raises(PolicyFileError, match="not an mjlearn policy file"):
        load_policy(model.save(tmp_path / "model.pt"))
    with pytest.raises(ConfigError, match="read from a file"):
        make_controller("policy", CRAZYFLIE)
    with pytest.raises(ConfigError, match="shape|expected"):
        PolicyController(_trained(CRAZYFLIE)).act({"state": np.zeros(9)})


def _trained(robot) -> Policy:
    """A policy with non-trivial weights: fitted a few steps to a state-dependent pull toward the target."""
    starts = StartSampler(robot, "hover", STATE_NAMES, None, seed=0).sample(512)
    policy = Policy(robot, STATE_NAMES, PolicyConfig(hidden=16))
    policy.normalise_on(starts)
    heading = policy.features.numpy(starts)
    labels = robot.hover_thrust + robot.param("exploration_sigma") * np.tanh(
        heading[:, :4] / heading[:, :4].std(0)
    )
    fit_policy(
        policy, starts, labels, steps=20, batch_size=128, lr=1e-2, generator=torch.Generator().manual_seed(0)
    )
    return policy
