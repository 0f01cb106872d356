"""MPC decision time of this checkout against an earlier commit, interleaved decision by decision.

    python scripts/ab_decisions.py --before REV [--pairs 200] [--out ab.json] CASE [CASE ...]

A shared machine's speed can swing 2x within minutes, so before/after figures from separate runs
compare poorly. Here REV's `mjlearn` (with its `models_xml`) is exported by `git archive` into a
temporary directory and imported as `mjlearn_before`; both versions' controllers are built alike and
their `MPCController.act` calls alternate on one torch thread (ABBA order), and the paired ratio
after / before is reported (median and quartiles over the pairs).

CASE is MODEL:PLANNER:N:T (the benchmark's decision: the Crazyflie at hover, as `mpc_ms` times it) or
stack:ROBOT (the controller `mjlearn run` flies on ROBOT, fed an exploration episode in order, as
`realtime_factor` times it).
"""

from __future__ import annotations

import argparse
import importlib
import io
import itertools
import json
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "mjlearn_before"


def export(revision: str, into: Path) -> str:
    """REV's mjlearn as the package `mjlearn_before` under `into`; returns REV's full commit hash."""
    commit = subprocess.run(
        ["git", "rev-parse", "--verify", f"{revision}^{{commit}}"], cwd=ROOT, capture_output=True, text=True
    )
    if commit.returncode:
        raise SystemExit(f"ab_decisions: {revision!r} is not a commit of this repository")
    archive = subprocess.run(
        ["git", "archive", "--format=tar", revision, "mjlearn", "models_xml"], cwd=ROOT, capture_output=True
    )
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(into, filter="data")
    (into / "mjlearn").rename(into / BEFORE)
    imports = re.compile(r"\bmjlearn(?=\.|\s+import|$)", re.MULTILINE)
    for path in (into / BEFORE).rglob("*.py"):
        path.write_text(imports.sub(BEFORE, path.read_text()))
    return commit.stdout.strip()


def decision(package: str, case: str):
    """A callable making one decision of `case` with `package`'s code."""
    mpc = importlib.import_module(f"{package}.bench.mpc")
    torch.manual_seed(0)
    if case.startswith("stack:"):
        robot, controller, observations = mpc._stack_controller(case.split(":", 1)[1], "mlp", True)
        controller.reset()
        pending = np.tile(robot.hover_thrust, (robot.control_latency, 1))
        steps = itertools.count()

        def act() -> None:
            x = observations[next(steps) % len(observations)]
            controller.act({"measured": x, "state": x, "pending_actions": pending})

        return act
    model_name, planner_name, n, horizon = case.split(":")
    robot = mpc.load_robot(mpc.ROBOT)
    planner = mpc.make_planner(
        planner_name, robot, samples=int(n), horizon=int(horizon), elites=min(50, int(n))
    )
    objective = mpc.make_objective("hover", robot, mpc.STATE_NAMES)
    # names as either side's package spells them (ModelDynamics before it was renamed LearnedDynamics)
    dynamics = getattr(mpc, "LearnedDynamics", None) or mpc.ModelDynamics
    controller = mpc.MPCController(robot, dynamics(mpc._fitted(model_name, robot)), planner, objective)
    hover = np.zeros(12)  # level and at rest at the hover height, as every commit's robot defines it
    hover[2] = robot.param("hover_height")
    observation = {"state": hover}
    return lambda: controller.act(observation)


def paired(before, after, pairs: int) -> dict:
    """Both callables timed in alternation (ABBA); per-pair ratios after / before."""
    for f in (before, after, before, after):
        f()
    times: dict[str, list[float]] = {"before": [], "after": []}
    for i in range(pairs):
        for name in ("before", "after") if i % 2 else ("after", "before"):
            start = time.perf_counter()
            (before if name == "before" else after)()
            times[name].append(1e3 * (time.perf_counter() - start))
    ratio = np.array(times["after"]) / np.array(times["before"])
    return {
        "before_ms": float(np.median(times["before"])),
        "after_ms": float(np.median(times["after"])),
        "ratio": float(np.median(ratio)),
        "ratio_q25": float(np.quantile(ratio, 0.25)),
        "ratio_q75": float(np.quantile(ratio, 0.75)),
        "pairs": pairs,
    }


def check_case(case: str) -> str:
    fields = case.split(":")
    ok = (len(fields) == 2 and fields[0] == "stack") or (
        len(fields) == 4 and fields[2].isdigit() and fields[3].isdigit()
    )
    if not ok:
        raise argparse.ArgumentTypeError(f"{case!r}: expected MODEL:PLANNER:N:T or stack:ROBOT")
    return case


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True, help="the commit to compare against")
    parser.add_argument("--pairs", type=int, default=200, help="decisions of each version (default 200)")
    parser.add_argument("--out", type=Path, help="JSON file of the results")
    parser.add_argument("cases", nargs="+", type=check_case, metavar="CASE")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    from mjlearn.bench.machine import machine

    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    results: dict = {"machine": machine(), "after": head, "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        results["before"] = export(args.before, Path(tmp))
        sys.path.insert(0, tmp)
        for case in args.cases:
            row = paired(decision(BEFORE, case), decision("mjlearn", case), args.pairs)
            results["cases"][case] = row
            print(
                f"{case:28s} before {row['before_ms']:8.3f} ms  after {row['after_ms']:8.3f} ms  "
                f"after/before {row['ratio']:.3f} [{row['ratio_q25']:.3f}, {row['ratio_q75']:.3f}]",
                flush=True,
            )
    if args.out:
        args.out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
