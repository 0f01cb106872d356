"""MPC on a GPU: decision time at N = 1000 .. 100 000 against the GPU's own FLOP floor, and the
seed-era reference (Lambert et al. 2019: N = 8000, T = 7 above 150 Hz on a Titan XP).

The model, its fused rollout and the objective run on the GPU; the planner draws its noise on the CPU
(torch.randn's numbers there to float32 rounding, `mjlearn.mpc.planners.noise`) and sends the float32
candidates over, and each decision ends by reading its costs and plan back, so the draw, both
transfers and the wait for the GPU are in its time, as in flight. The floor is the network's matrix products (as
`mpc_floor_ms` counts them) at the GPU's own float32 matmul rate. Without CUDA the section says so
and measures nothing; `device="cpu"` runs the same figures on the CPU (the tests do).
"""

from __future__ import annotations

import torch

from mjlearn.bench.mpc import ROBOT, _decision_ms, _fitted, _floor_ms, matmul_gflops, one_torch_thread
from mjlearn.bench.timing import measure
from mjlearn.mpc.planners import make_planner
from mjlearn.robots import load_robot

GPU_SIZES = ((1000, 10), (10_000, 10), (100_000, 10))  # (N, T)
SEED_SIZE = (8000, 7)  # Lambert et al. 2019's (N, T), planned above SEED_HZ on a Titan XP
SEED_HZ = 150.0
PLANNERS = ("shooting", "random")


def mpc_gpu(quick: bool = False, device: str | None = None) -> dict:
    """`mpc_ms` per planner x (N, T) on the GPU beside `floor_ms`, their `ratio` and `noise_ms` (the
    candidates drawn alone, on the CPU); `seed_reference`: each planner's decision rate at the seed's
    N x T (`shooting_hz`, `random_hz`) beside its 150 Hz. `device`: default CUDA when torch sees one
    (otherwise {"skipped": why}); quick: N = 1000 and the seed's size only."""
    if device is None:
        if not torch.cuda.is_available():
            return {"skipped": "no CUDA device (torch.cuda.is_available() is False): nothing measured"}
        device = "cuda"
    on_gpu = torch.device(device).type == "cuda"
    robot = load_robot(ROBOT)
    sizes = [*(GPU_SIZES[:1] if quick else GPU_SIZES), SEED_SIZE]
    repeats = 3 if quick else 9
    with one_torch_thread():  # the CPU side (noise, objective's x0 part) as the stack runs it
        model = _fitted("mlp", robot, device)
        rate = matmul_gflops(size=4096 if on_gpu else 512, repeats=5, device=device)
        results: dict = {
            "device": torch.cuda.get_device_name(device) if on_gpu else "cpu",
            "matmul_gflops_f32": rate,
        }
        for planner in PLANNERS:
            for n, horizon in sizes:
                mpc_ms = _decision_ms(model, planner, n, horizon, repeats)
                floor_ms = _floor_ms(n, horizon, rate)
                results[f"mlp.{planner}.N{n}_T{horizon}"] = {
                    "mpc_ms": mpc_ms,
                    "floor_ms": floor_ms,
                    "ratio": mpc_ms / floor_ms,
                    "noise_ms": _noise_ms(robot, planner, n, horizon, repeats),
                }
    n, horizon = SEED_SIZE
    rates = {f"{p}_hz": 1e3 / results[f"mlp.{p}.N{n}_T{horizon}"]["mpc_ms"] for p in PLANNERS}
    results["seed_reference"] = {"N": n, "T": horizon, **rates, "reference_hz": SEED_HZ}
    return results


def _noise_ms(robot, planner_name: str, n: int, horizon: int, repeats: int) -> float:
    """The decision's candidates drawn alone, on the CPU where planners draw them: the part of
    `mpc_ms` a GPU cannot take."""
    planner = make_planner(planner_name, robot, samples=n, horizon=horizon)
    shape = (n,) if planner_name == "shooting" else (n, horizon)
    draw = lambda: planner.sample(planner.hover, planner.sigma, *shape)  # noqa: E731
    return 1e3 * measure(draw, repeats=repeats, warmup=1)["median_s"]
