"""One benchmark suite: every speed figure beside its reference, measured in the same run.

Only ratios hold from run to run on a noisy machine, so each figure is measured next to its reference
(bare dm_control, bare mj_step, raw mujoco.rollout, this machine's matmul rate) in the same run.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
import traceback

# JSON key -> (module under mjlearn.bench, function); each function takes quick: bool and returns a dict
SECTIONS = {
    "machine": ("machine", "machine"),
    "loop_vs_dm_control": ("collect", "loop_vs_dm_control"),
    "loop_vs_mj_step": ("collect", "loop_vs_mj_step"),
    "fastpath_vs_rollout": ("collect", "fastpath_vs_rollout"),
    "rollout_throughput": ("render", "rollout_throughput"),
    "render_fps": ("render", "render_fps"),
    "encode_fps": ("render", "encode_fps"),
    "train_s_per_epoch": ("models", "train_s_per_epoch"),
    "predict_throughput": ("models", "predict_throughput"),
    "mpc_ms": ("mpc", "mpc_ms"),
    "mpc_floor_ms": ("mpc", "mpc_floor_ms"),
    "mpc_floor_ratio": ("mpc", "mpc_floor_ratio"),
    "realtime_factor": ("mpc", "realtime_factor"),
    "oracle_ms": ("mpc", "oracle_ms"),
    "mpc_gpu": ("gpu", "mpc_gpu"),
    "policy_us": ("policy", "policy_us"),
    "run_s": ("stack", "run_s"),
    "grid_cells_per_min": ("grid", "grid_cells_per_min"),
    "study_overhead": ("grid", "study_overhead"),
    "lockstep_speedup": ("lockstep", "lockstep_speedup"),
}


def run_sections(keys: list[str], quick: bool, log=None) -> tuple[dict, list[str]]:
    """Measure the sections `keys`; a section that raises is recorded as an error, never losing the others.

    Returns (results by key plus "quick" and "total_s", the keys that failed).
    """
    say = log or (lambda message: print(message, file=sys.stderr, flush=True))
    results: dict = {"quick": quick}
    failed = []
    started = time.perf_counter()
    for key in keys:
        module_name, function_name = SECTIONS[key]
        say(f"bench: {key} ...")
        section_start = time.perf_counter()
        try:
            module = importlib.import_module(f"mjlearn.bench.{module_name}")
            results[key] = getattr(module, function_name)(quick=quick)
        except Exception as error:  # one broken figure must not lose the others
            traceback.print_exc()
            results[key] = {"error": f"{type(error).__name__}: {error}"}
            failed.append(key)
        say(f"bench: {key} took {time.perf_counter() - section_start:.1f} s")
    results["total_s"] = time.perf_counter() - started
    return results, failed


def table(results: dict) -> str:
    """Every figure on its own line, `dotted.key  value`."""
    rows: list[tuple[str, object]] = []
    _flatten("", results, rows)
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {_show(value)}" for name, value in rows)


def _flatten(prefix: str, value, rows: list[tuple[str, object]]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), item, rows)
    else:
        rows.append((prefix, value))


def _show(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)
