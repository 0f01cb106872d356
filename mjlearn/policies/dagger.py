"""Distillation of the MPC into a policy by DAgger, entirely inside the learned model.

Round 0 flies the MPC itself in the model from sampled starts; every later round flies the current
policy. Each visited state is labelled with the MPC's action there (one MPC per rollout shadows it, so
its warm start follows the trajectory as it would in flight), the labels are added to the aggregate
and the policy is refitted on all of them (Ross et al., 2011), optionally keeping the weights that best
predict the labels of held-out rollouts. No flight of the true robot is used beyond the exploration data the
model was fitted on. Each round labels exactly `rollouts x rollout_steps` states: a rollout whose
features leave their training spread by `escape_std` standard deviations (or turn non-finite)
restarts from a fresh start. On a tracking task each rollout starts at a random time of the reference
(`StartSampler.sample_along`) and the policy and the labelling MPC see the reference as a flight's
observation holds it at each step: the policy learns to follow it, not to hold the target.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from mjlearn.controllers.policy import Policy, PolicyConfig
from mjlearn.core.budgets import FLOAT64, Need, check_sizes, planner_need, training_need
from mjlearn.errors import ConfigError, check_positive
from mjlearn.mpc.dynamics import OneStepModel
from mjlearn.policies.imitation import fit_policy
from mjlearn.policies.starts import StartSampler
from mjlearn.sim.loop import Controller


@dataclass(frozen=True)
class DistillConfig:
    """DAgger rounds in the learned model and the refit after each."""

    rounds: int = 4  # DAgger rounds; round 0 flies the MPC, later rounds the policy being trained
    rollouts: int = 4  # rollouts in the model per round, side by side
    rollout_steps: int = 500  # control steps per rollout: each round labels rollouts x rollout_steps states
    steps: int = 2000  # Adam steps of each refit, over all labels so far
    batch_size: int = 256  # labels per Adam step
    lr: float = 1e-3  # Adam learning rate
    escape_std: float = 10.0  # a rollout restarts when a feature strays this many training stds
    validation: float = 0.0  # share of each round's rollouts held out to pick each refit's weights (0: none)
    # N of the labelling MPC, or the flight MPC's N where that is larger: labels are made offline in
    # the model, where no control period binds, and a sampling planner's choice carries less of its
    # samples' noise the more samples it has (docs/policies.md: Ionocraft seeds 1 and 3, 0.63 / 1.05 cm
    # RMS labelled at the flight's N = 50, 0.20 / 0.32 cm at 500)
    expert_samples: int = 500

    def __post_init__(self) -> None:
        for name in ("rounds", "rollouts", "rollout_steps", "steps", "batch_size", "expert_samples"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"distill {name} must be a whole number >= 1, got {value!r}")
        check_positive("distill lr", self.lr)
        check_positive("distill escape_std", self.escape_std)
        if not (isinstance(self.validation, (int, float)) and 0.0 <= self.validation < 1.0):
            raise ConfigError(f"distill validation must lie in [0, 1), got {self.validation!r}")
        check_sizes(self, "distill")

    @property
    def labels_per_round(self) -> int:
        return self.rollouts * self.rollout_steps

    def memory_needs(
        self, network: PolicyConfig, n_variables: int, model_units: int, mpc_horizon: int
    ) -> list[Need]:
        """What distilling a policy of `network` on `n_variables` observations holds at once: its training
        (float64), the labels of every round, and the labelling MPCs' candidates (one per rollout) on a
        model of `model_units` units per row (mjlearn.core.budgets)."""
        labelling = f"labelling MPC ({self.rollouts} rollouts)"
        expert = planner_need(self.expert_samples, mpc_horizon, n_variables, model_units, labelling)
        return [
            training_need(
                f"{network.field}, batch_size",
                str(self.batch_size),
                network.parameters(n_variables),
                self.batch_size * network.hidden * network.layers,
                FLOAT64,
                "the policy's weights, gradients and Adam state and a batch's activations",
            ),
            Need(
                "distill rounds x rollouts x rollout_steps",
                f"{self.rounds} x {self.rollouts} x {self.rollout_steps}",
                self.rounds * self.labels_per_round * (4 + n_variables) * FLOAT64,
                "the distillation's labels",
            ),
            dataclasses.replace(expert, bytes=expert.bytes * self.rollouts),
        ]


ExpertFactory = Callable[[int], Controller]  # slot -> an MPC reading the model's state under "state"


def distill(
    policy: Policy,
    model: OneStepModel,
    expert: ExpertFactory,
    starts: StartSampler,
    config: DistillConfig,
    generator: torch.Generator,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Train `policy` by DAgger on `model`, labelled by `expert` MPCs; return the per-round history.

    Raises ConfigError for a model with history: its rollouts would need the windows of the actions
    the policy applied, and the labelling MPC keeps its own (the actions it chose) instead.
    """
    if getattr(model, "history", 0):
        raise ConfigError(
            f"distill needs a model without history (this one has history={model.history}): the "
            f"labelling MPC's window would hold its own actions, not the policy's; use bptt"
        )
    experts = [expert(slot) for slot in range(config.rollouts)]
    held = round(config.validation * config.rollouts) if config.rollouts > 1 else 0
    train, val, rounds = None, None, []
    for index in range(config.rounds):
        flown, labelled, references, restarts = labelled_rollouts(
            policy, index > 0, model, experts, starts, config
        )
        arrays = (flown, labelled) if references is None else (flown, labelled, references)
        train = _aggregate(train, [a[:, held:] for a in arrays])
        val = _aggregate(val, [a[:, :held] for a in arrays])
        states, actions, *refs = train
        fit = fit_policy(
            policy,
            states,
            actions,
            steps=config.steps,
            batch_size=config.batch_size,
            lr=config.lr,
            generator=generator,
            held_out=val if held else None,
            references=refs[0] if refs else None,
        )
        labels = len(train[0]) + len(val[0])
        rounds.append(
            {"round": index, "labels": labels, "held_out": len(val[0]), "restarts": restarts, **fit}
        )
        if log:
            score = f", held-out {fit['val_loss']:.3g} (step {fit['best_step']})" if "val_loss" in fit else ""
            log(
                f"distill round {index}: {labels} labels, {restarts} restarts, "
                f"loss {fit['loss']:.3g}{score} (mean square thrust error in exploration sigmas squared)"
            )
    return {"rounds": rounds, "labels": rounds[-1]["labels"], "final_loss": rounds[-1]["loss"]}


def _aggregate(kept: list[np.ndarray] | None, new: list[np.ndarray]) -> list[np.ndarray]:
    """The labels so far with a round's (rollout_steps, rollouts, ...) arrays added, one row per label."""
    rows = [a.reshape(-1, *a.shape[2:]) for a in new]
    return rows if kept is None else [np.concatenate([a, b]) for a, b in zip(kept, rows)]


class _Clock:
    """Each rollout's time on a tracking task's reference (None: the task has none)."""

    def __init__(self, starts: StartSampler, n: int):
        self.starts = starts
        self.x, self.times = starts.sample_along(n) if starts.tracking else (starts.sample(n), None)

    def restart(self, slot: int) -> np.ndarray:
        """A fresh start for rollout `slot` (and a fresh time on the reference)."""
        if self.times is None:
            return self.starts.sample(1)[0]
        x, times = self.starts.sample_along(1)
        self.times[slot] = times[0]
        return x[0]

    def reference(self) -> np.ndarray | None:
        """(n, H + 1, 3) each rollout's reference now, then a control step on (None: no reference)."""
        if self.times is None:
            return None
        points = self.starts.reference(self.times)
        self.times = self.times + self.starts.control_dt
        return points


def labelled_rollouts(
    policy: Policy,
    fly_policy: bool,
    model: OneStepModel,
    experts: list[Controller],
    starts: StartSampler,
    config: DistillConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """Fly `policy` (with `fly_policy`; else the experts themselves) in the model; return every visited
    state with the expert's action there, (rollout_steps, rollouts, d) and (..., nu), the reference
    each saw ((..., H + 1, 3); None on a task without one) and the restarts."""
    n, steps = len(experts), config.rollout_steps
    clock = _Clock(starts, n)
    x = clock.x
    for controller in experts:
        controller.reset()
    visited = np.empty((steps, n, x.shape[1]))
    labels = np.empty((steps, n, policy.robot.nu))
    seen = None if clock.times is None else np.empty((steps, n, starts.task.points + 1, 3))
    restarts = 0
    for t in range(steps):
        reference = clock.reference()
        views = [{"state": row} for row in x]
        if reference is not None:
            seen[t] = reference
            for view, points in zip(views, reference):
                view["reference"] = points
        labels[t] = np.stack([controller.act(view) for controller, view in zip(experts, views)])
        visited[t] = x
        with torch.no_grad():
            refs = None if reference is None else torch.from_numpy(reference)
            u = policy.actions(torch.from_numpy(x), refs).numpy() if fly_policy else labels[t]
            x = model.predict(torch.from_numpy(x), torch.from_numpy(u)).cpu().numpy()
        after = None if reference is None else starts.reference(clock.times)
        for slot in np.flatnonzero(escaped(policy, x, config.escape_std, after)):
            x[slot] = clock.restart(slot)
            experts[slot].reset()
            restarts += 1
    return visited, labels, seen, restarts


def escaped(
    policy: Policy, x: np.ndarray, escape_std: float, reference: np.ndarray | None = None
) -> np.ndarray:
    """(n,) whether each state is non-finite or has a feature `escape_std` training stds from its mean
    (`reference`: each state's (H + 1, 3), for a policy that tracks one)."""
    finite = np.all(np.isfinite(x), axis=1)
    features = policy.features.numpy(np.where(finite[:, None], x, 0.0), reference)
    net = policy.network
    spread = np.abs(features - net.feature_mean.numpy()) / net.feature_scale.numpy()
    return ~finite | np.any(spread > escape_std, axis=1)
