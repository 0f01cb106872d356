"""Lockstep flights: K episodes decided in one batched planner call give each episode the flight it
gives alone (to float32 rounding), end on their own, and refuse what they cannot fly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from model_data import flight, one_torch_thread  # noqa: F401 (one torch thread: a fixture)
from rounding import EPS32, sum_rounding

from mjlearn import suite
from mjlearn.bench.common import near_hover
from mjlearn.errors import ConfigError
from mjlearn.experiments.collect import task_options
from mjlearn.experiments.config import RunConfig
from mjlearn.experiments.flight import make_flight_controller
from mjlearn.experiments.grid import GridOptions
from mjlearn.experiments.study import StudyConfig, run_study
from mjlearn.models import make_model
from mjlearn.models.fused import FusedRollout
from mjlearn.mpc.lockstep import LockstepMPC, stack_networks
from mjlearn.mpc.planners.noise import Gaussian, draw_rows
from mjlearn.robots import load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.sim.lockstep import run_lockstep
from mjlearn.sim.loop import BaseCallback, Episode
from mjlearn.sim.sensors import ObservationModel

HIDDEN = 100  # the stack's network width: the terms of each float32 sum in a prediction


class Flown(BaseCallback):
    """The true states and decided actions of one episode."""

    def __init__(self):
        self.states, self.actions = [], []

    def after_control_step(self, transition) -> None:
        self.states.append(np.array(transition.next_observation["state"]))
        self.actions.append(np.array(transition.action))


def fitted(robot_name: str, model: str = "mlp", seed: int = 0):
    """A model of the stack's architecture fitted a little on noisy-PID hover flights: enough for
    flights that hold hover for a few tenths of a second (a tumbling one would amplify rounding)."""
    options = dict(RunConfig(robot=robot_name, model=model, video=False).resolve().model_options)
    if model == "mlp":
        options |= {"epochs": 10, "seed": seed}
    net = make_model(model, robot_name, STATE_NAMES, **options)
    net.fit(flight(robot_name, episodes=4, steps=100))
    return net


def episode(config: RunConfig, controller, index: int, seconds: float) -> tuple[Episode, Flown]:
    """Flight `index`'s episode: its own start, sensor stream and environment."""
    robot = config.robot_spec()
    env = suite.load(
        config.robot, "hover", task_kwargs=task_options(robot, 0), environment_kwargs={"time_limit": seconds}
    )
    env.task.seed(500 + index)
    flown = Flown()
    observer = ObservationModel.for_robot(robot, config.obs, config.noise)
    return Episode(env, controller, [flown], observer=observer, observer_seed=900 + index), flown


def alone(config: RunConfig, model, index: int, seconds: float) -> Flown:
    controller = make_flight_controller(config, config.robot_spec(), model, torch.device("cpu"))
    flight, flown = episode(config, controller, index, seconds)
    flight.start()
    while not flight.done:
        flight.step(controller.act(flight.view()))
    return flown


def in_lockstep(config: RunConfig, models, seconds: list[float]) -> list[Flown]:
    robot = config.robot_spec()
    controllers = [make_flight_controller(config, robot, m, torch.device("cpu")) for m in models]
    pairs = [episode(config, c, i, s) for i, (c, s) in enumerate(zip(controllers, seconds))]
    run_lockstep([flight for flight, _ in pairs], LockstepMPC(controllers))
    return [flown for _, flown in pairs]


def assert_same_flight(a: Flown, b: Flown) -> None:
    """The same flight to float32 rounding: each step's prediction sums HIDDEN-term products in
    float32, compounded once per step flown, at the magnitude of the states."""
    assert len(a.states) == len(b.states)
    states = np.array(a.states)
    tolerance = sum_rounding(states, len(states) * HIDDEN, EPS32)
    np.testing.assert_allclose(np.array(b.states), states, rtol=0, atol=tolerance)
    actions = np.array(a.actions)
    np.testing.assert_allclose(
        np.array(b.actions), actions, rtol=0, atol=sum_rounding(actions, len(actions) * HIDDEN, EPS32)
    )


@pytest.mark.parametrize(
    ("robot", "seconds"),
    [("ionocraft", 0.03), ("crazyflie", 0.3)],  # random N=50 T=20; mppi N=1000, offset-free, terminal, guide
)
def test_a_seed_flies_alone_as_in_a_batch_of_eight(robot, seconds):
    config = RunConfig(robot=robot, video=False).resolve()
    models = [fitted(robot, seed=s) for s in range(8)]  # eight models of one class: a study's seeds
    batch = in_lockstep(config, models, [seconds] * 8)
    for index in (0, 5):
        assert_same_flight(alone(config, models[index], index, seconds), batch[index])
    assert not np.allclose(batch[0].actions, batch[5].actions)  # each flew its own start and model


def test_episodes_end_on_their_own_and_the_rest_fly_on():
    config = RunConfig(robot="ionocraft", video=False).resolve()
    model = fitted("ionocraft")
    seconds = [0.01, 0.03, 0.02]
    batch = in_lockstep(config, [model] * 3, seconds)
    assert [len(f.states) for f in batch] == [round(s / config.robot_spec().control_dt) for s in seconds]
    assert_same_flight(alone(config, model, 1, seconds[1]), batch[1])


def test_dynamics_without_a_fused_rollout_and_unbatched_planners_fly_flight_by_flight():
    """Least squares (no fused rollout) under CEM (no batched plan): the same flights, one by one."""
    config = dataclasses.replace(
        RunConfig(robot="ionocraft", model="lstsq", planner="cem", video=False)
    ).resolve()
    models = [fitted("ionocraft", "lstsq", seed=s) for s in range(2)]
    batch = in_lockstep(config, models, [0.02, 0.02])
    assert_same_flight(alone(config, models[1], 1, 0.02), batch[1])


def test_lockstep_refuses_compute_delay_and_foreign_controllers():
    config = RunConfig(robot="ionocraft", video=False).resolve()
    model = fitted("ionocraft")
    robot = config.robot_spec()
    controllers = [make_flight_controller(config, robot, model, torch.device("cpu")) for _ in range(2)]
    flights = [episode(config, c, i, 0.01)[0] for i, c in enumerate(controllers)]
    with pytest.raises(ConfigError, match="another controller"):
        run_lockstep(flights[::-1], LockstepMPC(controllers))
    flights[1].compute_delay = True
    with pytest.raises(ConfigError, match="compute_delay"):
        run_lockstep(flights, LockstepMPC(controllers))
    with pytest.raises(ConfigError, match="MPCController"):
        LockstepMPC([])


def test_stacked_networks_predict_each_block_through_its_own_network_from_its_own_start():
    robot = load_robot("crazyflie")
    models = [fitted("crazyflie", seed=s) for s in range(3)]
    stacked = FusedRollout(stack_networks([m.folded() for m in models]), by_member=False)
    generator = torch.Generator().manual_seed(0)
    x0 = torch.tensor(near_hover(robot, 1, 3).states[:3])
    actions = torch.tensor(robot.hover_thrust) + 1e-3 * torch.randn(
        3, 40, 7, 4, generator=generator, dtype=torch.float64
    )
    offset = 1e-4 * torch.randn(3, 12, generator=generator, dtype=torch.float64)
    out = stacked.run(x0, actions.view(-1, 7, 4).float(), None, blocks=3, offset=offset).view(3, 40, 7, 12)
    for k, model in enumerate(models):
        own = model.rollout(x0[k], actions[k].float(), offset=offset[k])
        scale = float(own.abs().max()) + float(x0[k].abs().max())
        np.testing.assert_allclose(
            out[k].numpy(), own.numpy(), rtol=0, atol=sum_rounding(scale, 7 * HIDDEN, EPS32)
        )
    with pytest.raises(ConfigError, match="one architecture"):
        narrow = make_model("mlp", "crazyflie", STATE_NAMES, hidden=50, epochs=1)
        narrow.fit(flight("crazyflie", episodes=4, steps=100))
        stack_networks([models[0].folded(), narrow.folded()])


def test_each_row_of_noise_is_its_own_generators_stream():
    generators = [torch.Generator().manual_seed(s) for s in (3, 4)]
    rows = draw_rows(generators, 64)
    for seed, row, generator in zip((3, 4), rows, generators):
        own = torch.Generator().manual_seed(seed)
        expected = Gaussian(64).draw(own)
        np.testing.assert_allclose(row.numpy(), expected.numpy(), rtol=4 * EPS32, atol=4 * EPS32)
        assert torch.equal(generator.get_state(), own.get_state())  # the same numbers consumed
    assert draw_rows(generators, 40) is None  # not a multiple of 16: each planner draws its own


def _study(tmp_path, lockstep: str) -> dict[str, dict]:
    """Two seeds of short runs of the MLP; each cell's metrics."""
    base = RunConfig(
        robot="ionocraft",
        video=False,
        seconds=0.02,
        explore_episodes=2,
        explore_steps=20,
        eval_episodes=2,
        model_options=(("epochs", 2),),
    )
    study = StudyConfig(seeds=(0, 1), base=base)
    out = tmp_path / lockstep
    run_study(study, out, GridOptions(workers=1, progress=False, lockstep=lockstep))
    return {p.parent.name: json.loads(p.read_text()) for p in sorted((out / "cells").glob("*/metrics.json"))}


@pytest.mark.slow  # ~30 s: two studies of two runs; the flights' own equality is tested fast above
def test_a_study_in_lockstep_gives_each_cell_the_flights_it_flies_alone(tmp_path):
    batched, alone_cells = _study(tmp_path, "auto"), _study(tmp_path, "off")
    assert sorted(batched) == sorted(alone_cells) and len(batched) == 2
    for name, metrics in batched.items():
        assert metrics["lockstep"] == 4  # both seeds' two flights of one model in one batch
        assert metrics["fit"]["stacked"] == 2  # both seeds' models in one fit (2 epochs: equal to rounding)
        assert "lockstep" not in alone_cells[name] and "stacked" not in alone_cells[name]["fit"]
        assert metrics["fit"]["best_epoch"] == alone_cells[name]["fit"]["best_epoch"]
        for ours, theirs in zip(metrics["eval_flights"], alone_cells[name]["eval_flights"]):
            assert ours["end_reason"] == theirs["end_reason"] and ours["seeds"] == theirs["seeds"]
            # the flown positions agree to float32 rounding of HIDDEN-term sums per step (20 steps), at 1 m
            bound = sum_rounding(1.0, 20 * HIDDEN, EPS32)
            assert abs(ours["pos_rms_m"] - theirs["pos_rms_m"]) <= bound
