"""`mjlearn rollout --controller policy` flies a policy through the robot's own sensor models (noise,
bias, rate, attitude filter), as `run` flies it, never through noise-free sensors."""

from __future__ import annotations

import torch
from model_data import one_torch_thread  # noqa: F401  (fixture)

from mjlearn import suite
from mjlearn.cli import main
from mjlearn.controllers.policy import Policy, PolicyConfig, PolicyController
from mjlearn.controllers.policy_file import load_policy, save_policy
from mjlearn.evaluation import flight_metrics
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.loop import run_episode
from mjlearn.sim.recorder import Recorder
from mjlearn.sim.sensors import ObservationModel

ROBOT = "crazyflie_real"  # noisy, biased, filtered sensors
SECONDS, SEED = 0.5, 5


def _metrics_line(policy_path, observer: ObservationModel) -> str:
    """The altitude/tilt/position part of rollout's second line, for the flight `observer` senses."""
    robot = load_robot(ROBOT)
    env = suite.load(ROBOT, "hover", task_kwargs={"random": SEED})
    policy = load_policy(policy_path, robot=robot.name, variables=STATE_NAMES)
    recorder = Recorder()
    controller = PolicyController(policy)
    record = run_episode(env, controller, [recorder], seconds=SECONDS, observer=observer, observer_seed=SEED)
    flown = recorder.dataset()
    m = flight_metrics(robot, "hover", flown.states, record, env.task.target, SECONDS, flown.actions)
    return (
        f"altitude error RMS {m['alt_rms_m']:.4g} m (max {m['alt_max_m']:.4g} m), "
        f"tilt RMS {m['tilt_rms_rad']:.4g} rad (max {m['tilt_max_rad']:.4g} rad), "
        f"position RMS {m['pos_rms_m']:.4g} m"
    )


def test_rollout_flies_a_policy_through_the_robots_sensor_models(tmp_path, capsys):
    robot = load_robot(ROBOT)
    policy = Policy(robot, STATE_NAMES, PolicyConfig(hidden=8, layers=2), seed=3)
    with torch.no_grad():  # an untrained policy acts hover; this one's thrusts follow its features
        policy.network.out.weight.fill_(0.3)
        policy.network.feature_scale.fill_(0.001)  # a mm or mrad of sensor noise: a unit
    path = save_policy(policy, tmp_path / "policy.pt")
    argv = ["rollout", "--controller", "policy", "--policy", str(path)]
    assert main([*argv, "--seconds", str(SECONDS), "--seed", str(SEED)]) == 0
    printed = capsys.readouterr().out.splitlines()[1]
    sensed = _metrics_line(path, ObservationModel.for_robot(robot, policy.observation))
    noise_free = _metrics_line(path, ObservationModel(policy.observation))
    assert sensed != noise_free  # the test can tell the two apart
    assert printed.startswith(sensed), (printed, sensed, noise_free)
