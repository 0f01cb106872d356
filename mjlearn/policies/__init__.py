"""Training policies on a learned model (section IV.B): distilled from its MPC, or through its gradient.

`train_policy(kind, ...)` makes a `mjlearn.controllers.policy.Policy` for the robot and the model's
observation variables, normalises its features on the training starts and trains it:
- "distill": DAgger imitation of the MPC inside the learned model (`dagger.py`);
- "bptt": gradient descent on the MPC's objective through the differentiable model (`bptt.py`).
`policy_configs(kind, options)` splits `--policy-option` pairs into the network's and the trainer's
settings, so a bad option is refused before any work. On a tracking task (track) a distilled policy
takes the reference in its input (REFERENCE_STEPS ahead, relative to the robot) and is trained along
it; bptt, whose cost is the hover objective, is refused there.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence

import torch

from mjlearn.controllers.policy import POLICY_KINDS, Policy, PolicyConfig
from mjlearn.data import Dataset
from mjlearn.errors import ConfigError, UnknownNameError
from mjlearn.policies.bptt import BPTTConfig, train_bptt
from mjlearn.policies.dagger import DistillConfig, ExpertFactory, distill
from mjlearn.policies.starts import StartSampler
from mjlearn.robots import Robot
from mjlearn.suite.objectives import Objective

TRAINERS: dict[str, type] = {"distill": DistillConfig, "bptt": BPTTConfig}
# The network each kind trains unless --policy-option says otherwise. An MPC's labels are noisy (a
# sampling planner's choice carries its samples' noise), and a 2 x 64 network fitted to them flew
# erratically where 1 x 32 flew steadily; bptt's gradients carry no such noise, and 2 x 64 held the
# Crazyflie closer (2.9 against 4.0 cm RMS on seed 0). See docs/policies.md.
NETWORKS: dict[str, PolicyConfig] = {
    "distill": PolicyConfig(hidden=32, layers=1),
    "bptt": PolicyConfig(hidden=64, layers=2),
}
# the rows of a tracking task's reference (mjlearn.suite.flyer.REFERENCE_POINTS = 30 ahead) a policy
# reads: where the reference will be in 5 to 30 control steps gives its velocity and acceleration
REFERENCE_STEPS = (5, 10, 20, 30)
SEED_OFFSET = 20_000  # policy training's random streams never repeat the exploration's or the flight's
NORMALISATION_STARTS = 4096  # starts drawn to set the features' scales


def policy_fields(kind: str) -> set[str]:
    """The `--policy-option` names a policy of `kind` takes (its network's and its trainer's fields)."""
    if kind not in TRAINERS:
        raise UnknownNameError("policy kind", kind, POLICY_KINDS)
    return {f.name for config in (PolicyConfig, TRAINERS[kind]) for f in dataclasses.fields(config)}


def policy_configs(kind: str, options: Mapping[str, object] = {}) -> tuple[PolicyConfig, object]:
    """(network config, trainer config) for `kind` with `options` applied to whichever has the field.

    Raises UnknownNameError for an unknown kind and ConfigError for an unknown or invalid option.
    """
    unknown = sorted(set(options) - policy_fields(kind))
    if unknown:
        raise ConfigError(
            f"unknown {kind} policy settings {unknown}: expected some of {sorted(policy_fields(kind))}"
        )
    trainer = TRAINERS[kind]
    network_fields = {f.name for f in dataclasses.fields(PolicyConfig)}
    trainer_fields = {f.name for f in dataclasses.fields(trainer)}
    network = dataclasses.replace(NETWORKS[kind], **{k: v for k, v in options.items() if k in network_fields})
    return network, trainer(**{k: v for k, v in options.items() if k in trainer_fields})


def train_policy(
    kind: str,
    *,
    robot: Robot,
    model,
    data: Dataset | None,
    task: str,
    objective: Objective,
    expert: ExpertFactory,
    mpc_horizon: int,
    observation: str,
    target: Sequence[float],
    options: Mapping[str, object] = {},
    seed: int = 0,
    log: Callable[[str], None] | None = None,
) -> Policy:
    """A policy of `kind` trained on `model` (a fitted mjlearn model) for `robot` and `task`.

    `expert(slot)` makes the MPC a distilled policy imitates (on the same model, reading "state");
    `objective` is the MPC's cost, which bptt minimises over `2 * mpc_horizon` steps unless its
    `horizon` option says otherwise. The training summary, with its wall time in "seconds", is kept
    in `policy.training`.
    """
    network, trainer = policy_configs(kind, options)
    started = time.perf_counter()
    seed = seed + SEED_OFFSET
    generator = torch.Generator().manual_seed(seed)
    starts = StartSampler(robot, task, model.variables, data, seed=seed)
    if starts.tracking and kind != "distill":
        raise ConfigError(
            f"a {kind} policy is trained on the hover objective and cannot track task {task!r}'s "
            "reference: use --controller distill (DAgger from the MPC that follows it)"
        )
    steps = REFERENCE_STEPS if starts.tracking else ()
    policy = Policy(
        robot,
        model.variables,
        network,
        target=target,
        observation=observation,
        kind=kind,
        seed=seed,
        reference_steps=steps,
    )
    if starts.tracking:
        states, times = starts.sample_along(NORMALISATION_STARTS)
        policy.normalise_on(states, starts.reference(times))
    else:
        policy.normalise_on(starts.sample(NORMALISATION_STARTS))
    if kind == "distill":
        summary = distill(policy, model, expert, starts, trainer, generator, log)
    else:
        horizon = trainer.horizon or 2 * mpc_horizon
        summary = train_bptt(policy, model, objective, starts, trainer, horizon, generator, log)
    policy.training = {
        "seconds": time.perf_counter() - started,
        "config": dataclasses.asdict(trainer),
        **summary,
    }
    return policy


__all__ = [
    "NETWORKS",
    "REFERENCE_STEPS",
    "TRAINERS",
    "BPTTConfig",
    "DistillConfig",
    "StartSampler",
    "policy_configs",
    "train_policy",
]
