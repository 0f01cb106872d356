"""Policy speed: one decision of a learned policy (`PolicyController.act`) beside the same network
evaluated through torch calls (`Policy.actions` on one row), per robot and network size (1 x 32 is
what `distill` trains, 2 x 64 what `bptt` trains)."""

from __future__ import annotations

import torch

from mjlearn.bench.timing import measure
from mjlearn.controllers.policy import Policy, PolicyConfig, PolicyController
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES

NETWORKS = {"1x32": PolicyConfig(hidden=32, layers=1), "2x64": PolicyConfig(hidden=64, layers=2)}


def policy_us(quick: bool = False) -> dict:
    """Median microseconds per decision, numpy (what flies) and torch (the reference, one torch thread
    as the stack flies), and their ratio."""
    calls = 200 if quick else 2000
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return {name: _measure(name, calls) for name in ("ionocraft", "crazyflie")}
    finally:
        torch.set_num_threads(threads)


def _measure(robot_name: str, calls: int) -> dict:
    results = {}
    robot = load_robot(robot_name)
    x = robot.hover_state + 1e-3
    for size, config in NETWORKS.items():
        policy = Policy(robot, STATE_NAMES, config)
        with torch.no_grad():  # non-zero weights, so no branch is trivial
            for parameter in policy.parameters():
                parameter.copy_(
                    0.1 * torch.randn(parameter.shape, generator=torch.Generator().manual_seed(0))
                )
        controller = PolicyController(policy)
        observation, row = {"state": x}, torch.from_numpy(x[None])

        def flown(controller=controller, observation=observation):
            return controller.act(observation)

        def through_torch(policy=policy, row=row):
            with torch.inference_mode():
                return policy.actions(row).numpy()

        # the median of single calls, as a flight's decision_ms_median (a mean would count preemptions)
        numpy_us = 1e6 * measure(flown, repeats=calls, warmup=50)["median_s"]
        torch_us = 1e6 * measure(through_torch, repeats=calls, warmup=50)["median_s"]
        control_us = 1e6 * robot.control_dt
        results[size] = {
            "numpy_us": numpy_us,
            "torch_us": torch_us,
            "torch_over_numpy_ratio": torch_us / numpy_us,
            "realtime_factor": control_us / numpy_us,
        }
    return results
