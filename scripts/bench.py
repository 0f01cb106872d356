"""One benchmark suite: every speed figure beside its reference, measured in the same run.

    python scripts/bench.py [--quick] [--out bench.json] [--only KEY,KEY]

Prints a table and writes JSON. Only ratios hold from run to run on a noisy machine, so each figure
is measured next to its reference (bare dm_control, bare mj_step, raw mujoco.rollout, this machine's
matmul rate) in the same run. The measurements live in mjlearn.bench.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
import traceback
from pathlib import Path

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.fileio import write_json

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
    "oracle_ms": ("mpc", "oracle_ms"),
    "run_s": ("stack", "run_s"),
    "grid_cells_per_min": ("grid", "grid_cells_per_min"),
}


def flatten(prefix: str, value, rows: list[tuple[str, object]]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            flatten(f"{prefix}.{key}" if prefix else str(key), item, rows)
    else:
        rows.append((prefix, value))


def show(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, under two minutes")
    parser.add_argument("--out", type=Path, default=Path("bench.json"))
    parser.add_argument("--only", default="", help="comma-separated JSON keys to measure (default: all)")
    args = parser.parse_args(argv)
    wanted = [k for k in args.only.split(",") if k] or list(SECTIONS)
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        print(
            f"bench: unknown section(s) {', '.join(unknown)}; expected {', '.join(SECTIONS)}", file=sys.stderr
        )
        return 2
    results: dict = {"quick": args.quick}
    failed = []
    started = time.perf_counter()
    for key in wanted:
        module_name, function_name = SECTIONS[key]
        print(f"bench: {key} ...", file=sys.stderr, flush=True)
        section_start = time.perf_counter()
        try:
            module = importlib.import_module(f"mjlearn.bench.{module_name}")
            results[key] = getattr(module, function_name)(quick=args.quick)
        except Exception as error:  # one broken figure must not lose the others
            traceback.print_exc()
            results[key] = {"error": f"{type(error).__name__}: {error}"}
            failed.append(key)
        print(f"bench: {key} took {time.perf_counter() - section_start:.1f} s", file=sys.stderr, flush=True)
    results["total_s"] = time.perf_counter() - started
    write_json(args.out, results)
    rows: list[tuple[str, object]] = []
    flatten("", results, rows)
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {show(value)}")
    print(f"wrote {args.out}" + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
