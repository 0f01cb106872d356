"""MPC speed: decision latency per planner x model x (N, T) against its arithmetic floor, the real-time
factor at each robot's stack defaults, and the oracle against raw mujoco.rollout.

Each figure is one `MPCController.act` (the whole decision: sampling, the batched prediction of the
horizon, the objective, the choice) timed on a fixed hover state, median over repeats, with torch on
one thread (the stack's `torch_threads`: MPC is many small products, and threads only contend).
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import torch

from mjlearn.bench.common import near_hover, stack_exploration
from mjlearn.bench.timing import measure
from mjlearn.models.fused import FusedRollout
from mjlearn.mpc.controller import MPCController
from mjlearn.mpc.dynamics import LearnedDynamics, OracleDynamics, is_oracle
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import Robot, available_robots, load_robot
from mjlearn.robots.state import STATE_NAMES
from mjlearn.suite.objectives import make_objective

SIZES = ((1000, 10), (5000, 20))  # (N candidates, T horizon steps)
PLANNERS = ("shooting", "cem", "random", "mppi")
MODELS = ("lstsq", "mlp")
ENSEMBLE_SIZE = (1000, 10)  # the ensemble's figures: N, T (5 members, TS-inf, 5 particles)
FLOOR_TARGET = 2.0  # a decision within twice the arithmetic of its network's products
ROBOT = "crazyflie"
STACK_ROBOTS = ("crazyflie", "ionocraft")  # and their realistic variants, where they exist


@contextlib.contextmanager
def one_torch_thread():
    """torch on one thread for the measurement, as the stack flies (RunConfig.torch_threads)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _fitted(name: str, robot: Robot, device: str = "cpu"):
    """A model fitted on random states near hover: enough to time it, not to fly it."""
    from mjlearn.models import make_model

    options = {} if name == "lstsq" else {"epochs": 1}
    model = make_model(name, robot.name, STATE_NAMES, device=device, **options)
    model.fit(near_hover(robot, episodes=4, steps=50))
    return model


def _latency(controller: MPCController, state: np.ndarray, repeats: int) -> dict:
    observation = {"state": state}
    return measure(lambda: controller.act(observation), repeats=repeats, warmup=2)


def _latency_ms(controller: MPCController, state: np.ndarray, repeats: int) -> float:
    return 1e3 * _latency(controller, state, repeats)["median_s"]


def _decision(model, planner_name: str, n: int, horizon: int, repeats: int) -> dict:
    """Timing of one decision of `planner_name` at N x T on `model`, on the model's device (see
    `measure`; a decision ends in reading its costs and plan back, so a GPU's work is in its time)."""
    robot = load_robot(ROBOT)
    planner = make_planner(planner_name, robot, samples=n, horizon=horizon, elites=min(50, n))
    objective = make_objective("hover", robot, STATE_NAMES)
    controller = MPCController(robot, LearnedDynamics(model), planner, objective, device=model.device)
    return _latency(controller, robot.hover_state, repeats)


def _decision_ms(model, planner_name: str, n: int, horizon: int, repeats: int) -> float:
    return 1e3 * _decision(model, planner_name, n, horizon, repeats)["median_s"]


def mpc_ms(quick: bool = False) -> dict:
    """Median decision latency (ms) per planner x model x (N, T); CEM runs its default iterations."""
    robot = load_robot(ROBOT)
    sizes = SIZES[:1] if quick else SIZES
    results: dict = {"torch_threads": 1}
    with one_torch_thread():
        for model_name in MODELS:
            model = _fitted(model_name, robot)
            for planner_name in PLANNERS:
                for n, horizon in sizes:
                    key = f"{model_name}.{planner_name}.N{n}_T{horizon}"
                    results[key] = _decision_ms(model, planner_name, n, horizon, 5 if quick else 15)
        ensemble = _fitted("ensemble", robot)
        n, horizon = ENSEMBLE_SIZE
        for planner_name in ("shooting", "random"):
            key = f"ensemble.{planner_name}.N{n}_T{horizon}"
            results[key] = _decision_ms(ensemble, planner_name, n, horizon, 3 if quick else 9)
    return results


def _mlp_flops_per_row(n_in: int, hidden: int, layers: int, n_out: int) -> int:
    widths = [n_in] + [hidden] * layers + [n_out]
    return sum(2 * a * b for a, b in zip(widths[:-1], widths[1:]))


# Table I's MLP on [x with cos/sin angles (15), u (4)] -> 12 changes: what a row of a decision costs
PER_ROW = _mlp_flops_per_row(15 + 4, 100, 2, 12)


def matmul_gflops(size: int = 512, repeats: int = 10, cpu: bool = False, device: str = "cpu") -> float:
    """This machine's float32 matmul rate (GFLOP/s) at a square size, with torch's threads
    (`cpu`: per second of the thread's CPU time rather than of wall time), or a GPU's (`device`,
    each product waited for)."""
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    on_gpu = torch.device(device).type == "cuda"

    def product() -> None:
        a @ b
        if on_gpu:  # a GPU returns before the product is done
            torch.cuda.synchronize(device)

    timing = measure(product, repeats=repeats, warmup=2)
    return 2 * size**3 / timing["median_cpu_s" if cpu else "median_s"] / 1e9


def _floor_ms(rows: int, horizon: int, rate: float) -> float:
    """The matrix products of `rows` x `horizon` MLP rows at `rate` GFLOP/s, in ms."""
    return 1e3 * PER_ROW * rows * horizon / (rate * 1e9)


def mpc_floor_ms(quick: bool = False) -> dict:
    """Each decision's arithmetic: the FLOPs of its network's products over the matmul rate.

    A decision makes N x T MLP row evaluations (x iterations for CEM); an ensemble propagated TS-inf
    makes N x P of them, each row through its own member (P = 5 particles). The floor ignores the
    objective, the sampling and the activations, so it is a bound, not something code reaches.
    """
    with one_torch_thread():
        rate = matmul_gflops(repeats=5 if quick else 10)
    results: dict = {"matmul_gflops_f32": rate, "mlp_flops_per_row": PER_ROW, "torch_threads": 1}
    for n, horizon in SIZES[:1] if quick else SIZES:
        flops = PER_ROW * n * horizon
        results[f"mlp.N{n}_T{horizon}"] = {"gflop": flops / 1e9, "floor_ms": _floor_ms(n, horizon, rate)}
    n, horizon = ENSEMBLE_SIZE
    results[f"ensemble.N{n}_T{horizon}"] = {"floor_ms": _floor_ms(5 * n, horizon, rate), "particles": 5}
    return results


def _products_ms(model, rows: int, horizon: int, repeats: int) -> float:
    """A decision's matrix products alone: its fused rollout's T x (first, hidden..., last layer) as
    the rollout makes them (two first-layer products in a tile that writes its carry directly), through
    its own tiles, layers and input views, into each tile's scratch rather than the buffer, so that
    repeats read the same inputs. What torch's BLAS makes of the arithmetic the floor counts: their
    ratio to the floor is the part of `ratio` no code around them can remove."""
    net = model.folded()
    fused, cpu = FusedRollout(net), torch.device("cpu")
    x0, actions = torch.zeros(len(model.variables)), torch.zeros(rows // net.members, horizon, 4)
    fused.run(x0, actions, None, blocks=net.members, shared=net.members > 1)  # builds the decision's tiles

    def products() -> None:
        for tile in fused.tiles(rows, horizon, cpu):
            layers, scratch = tile.layers, tile.scratch
            product = layers.product
            for features, *_ in tile.steps:
                if scratch.direct_carry:
                    product(layers.carried, features, out=scratch.carry)
                    h = product(layers.units, features, out=scratch.units)
                else:
                    h = product(layers.first, features, out=scratch.entry)[..., net.carry :, :]
                for weight, out in zip(layers.hidden, scratch.activations):
                    h = product(weight, h, out=out)
                product(layers.last, h, out=scratch.carry)

    return 1e3 * measure(products, repeats=repeats, warmup=1)["median_s"]


def mpc_floor_ratio(quick: bool = False) -> dict:
    """Decision time over its FLOP floor, measured in alternation with this machine's matmul rate.

    For the MLP with `shooting` (Algorithm 1) and `random` (per-step sequences) at each size, and
    the 5-member ensemble (TS-inf) at N = 1000; the target is FLOOR_TARGET.
    """
    robot = load_robot(ROBOT)
    cases = [("mlp", planner, n, horizon) for n, horizon in SIZES for planner in ("shooting", "random")]
    cases += [("ensemble", planner, *ENSEMBLE_SIZE) for planner in ("shooting", "random")]
    if quick:
        cases = [case for case in cases if case[2] * case[3] <= 10_000]
    results: dict = {"target": FLOOR_TARGET, "torch_threads": 1}
    with one_torch_thread():
        models = {name: _fitted(name, robot) for name in ("mlp", "ensemble")}
        for name, planner, n, horizon in cases:
            rows = n * (5 if name == "ensemble" else 1)
            repeats = 3 if quick else (5 if rows * horizon > 20_000 else 9)
            wall, cpu, floors, cpu_floors, products = [], [], [], [], []
            for _ in range(3):  # decision and floor in alternation: load on the machine hits both alike
                timing = _decision(models[name], planner, n, horizon, repeats)
                wall.append(1e3 * timing["median_s"])
                cpu.append(1e3 * timing["median_cpu_s"])
                floors.append(_floor_ms(rows, horizon, matmul_gflops(repeats=5)))
                cpu_floors.append(_floor_ms(rows, horizon, matmul_gflops(repeats=5, cpu=True)))
                products.append(_products_ms(models[name], rows, horizon, repeats))
            decision, floor = float(np.median(wall)), float(np.median(floors))
            decision_cpu, floor_cpu = float(np.median(cpu)), float(np.median(cpu_floors))
            results[f"{name}.{planner}.N{n}_T{horizon}"] = {
                "decision_ms": decision,
                "floor_ms": floor,
                "ratio": decision / floor,
                "products_ms": float(np.median(products)),  # the network's products alone
                "products_ratio": float(np.median(products)) / floor,
                "decision_cpu_ms": decision_cpu,
                "floor_cpu_ms": floor_cpu,
                "ratio_cpu": decision_cpu / floor_cpu,  # both in CPU time: what the code needs of a core
            }
    return results


def _stack_robots() -> list[str]:
    """The shipped robots and their realistic variants (`NAME_real`), where the variants exist."""
    known = set(available_robots())
    return [name for base in STACK_ROBOTS for name in (base, f"{base}_real") if name in known]


def _stack_controller(robot_name: str, model_name: str, quick: bool):
    """The flight's MPC controller at the stack's defaults for this robot, on a model fitted to a
    little of the stack's own exploration data (the oracle needs none); and the observations to feed it."""
    from mjlearn.experiments.config import RunConfig
    from mjlearn.experiments.flight import make_flight_controller
    from mjlearn.models import make_model

    config = RunConfig(robot=robot_name, model=model_name, video=False).resolve()
    robot = config.robot_spec()
    data = stack_exploration(robot_name, config, quick)
    model = None
    if not is_oracle(model_name):
        options = {**dict(config.model_options), "epochs": 20}  # the architecture of the stack's model
        model = make_model(model_name, robot.name, data.variables, **options)
        model.fit(data)
    controller = make_flight_controller(config, robot, model, torch.device("cpu"))
    return robot, controller, data.episode(0)[1]


def realtime_factor(quick: bool = False) -> dict:
    """Control period / median decision time of the flight's MPC at each robot's stack defaults.

    The controller is the one `mjlearn run` flies (experiments.flight.make_flight_controller: the
    robot's default planner, N, T, objective, model architecture and history), fed one exploration
    episode's sensor observations in order, so its history window and warm start evolve as in flight;
    for the learned MLP and for the oracle, on each robot and each realistic variant that exists.
    """
    results: dict = {"torch_threads": 1, "target": 1.0}
    decisions = 30 if quick else 150
    with one_torch_thread():
        for robot_name in _stack_robots():
            results[robot_name] = {}
            for model_name in ("mlp", "oracle"):
                robot, controller, observations = _stack_controller(robot_name, model_name, quick)
                count = decisions // 5 if is_oracle(model_name) else decisions
                controller.reset()
                cpu = []
                pending = np.tile(robot.hover_thrust, (robot.control_latency, 1))  # actions on their way
                for x in observations[: count + 2]:
                    start = time.thread_time()
                    controller.act({"measured": x, "state": x, "pending_actions": pending})
                    cpu.append(time.thread_time() - start)
                median = float(np.median(controller.latencies_ms[2:]))  # after two warm-up decisions
                period = 1e3 * robot.control_dt
                entry = {"decision_ms": median, "control_ms": period, "realtime_factor": period / median}
                if not is_oracle(model_name):  # the oracle's work is in MuJoCo's threads, not this one
                    median_cpu = 1e3 * float(np.median(cpu[2:]))
                    entry |= {"decision_cpu_ms": median_cpu, "realtime_factor_cpu": period / median_cpu}
                results[robot_name][model_name] = {**entry, "decisions": len(controller.latencies_ms) - 2}
    return results


def oracle_ms(quick: bool = False) -> dict:
    """The oracle's decision at (1000, 10) against raw mujoco.rollout of the same batch."""
    from mujoco import rollout as mj_rollout

    robot = load_robot(ROBOT)
    n, horizon = (200, 10) if quick else (1000, 10)
    dynamics = OracleDynamics(robot)
    planner = make_planner("shooting", robot, samples=n, horizon=horizon)
    controller = MPCController(robot, dynamics, planner, make_objective("hover", robot, STATE_NAMES))
    repeats = 3 if quick else 7
    with one_torch_thread():
        decision = _latency_ms(controller, robot.hover_state, repeats)
    initial = dynamics.initial_state(robot.hover_state)
    controls = np.tile(robot.hover_thrust, (n, horizon * robot.n_substeps, 1))
    states = np.empty((n, horizon * robot.n_substeps, initial.size))
    sensors = np.empty((n, horizon * robot.n_substeps, dynamics.model.nsensordata))

    def raw() -> None:
        mj_rollout.rollout(
            dynamics.model,
            dynamics.data,
            initial,
            controls,
            state=states,
            sensordata=sensors,
            persistent_pool=True,
        )

    raw_ms = 1e3 * measure(raw, repeats=repeats, warmup=1)["median_s"]
    return {
        "N": n,
        "T": horizon,
        "physics_steps": n * horizon * robot.n_substeps,
        "threads": len(dynamics.data),
        "oracle_decision_ms": decision,
        "raw_rollout_ms": raw_ms,
        "overhead": decision / raw_ms,
    }
