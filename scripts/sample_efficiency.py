"""The sample-efficiency curve: success and position RMS against real-environment transitions (log x).

    python scripts/sample_efficiency.py --out docs/figures/sample-efficiency.png \\
        --point "SAC:1500:runs/eval/sac1500/results.json:runs/baselines" ... \\
        --cited "MPC (MLP, MPPI):1500:20:20:0.0129:7.3:10"

Each --point is METHOD:TRANSITIONS:RESULTS (a `mjlearn study` of the checkpoints flown with
`--controller sb3`) and optionally :DIR (where scripts/baselines.py wrote `{method}_seed{seed}.json`,
for the training wall time); each --cited is METHOD:TRANSITIONS:SUCCESSES:N:RMS_M:DECISION_MS:ALOFT_S
of a result published elsewhere (drawn hollow; RMS_M "-" where no seed succeeded). The PNG draws the success rate and the median time
aloft (a learner's progress before it succeeds); the table gives the RMS of the successes. Prints the markdown table (Wilson 95 % intervals) and the
transitions at which each method first succeeds on >= 80 % of seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import mjlearn  # noqa: F401  (settles MUJOCO_GL first)
from mjlearn.evaluation.statistics import wilson_interval

FIRST = 0.8  # the success rate a method must reach
DODGE = 0.012  # log10 x offset between methods drawn at one budget (1500 is drawn at 1430-1570)


def study_point(method: str, transitions: str, results: str, train_dir: str | None = None) -> dict:
    """One checkpoint's row from a study's results.json (and the training's wall time)."""
    row = json.loads(Path(results).read_text())["rows"][0]
    point = {
        "method": method,
        "transitions": int(transitions),
        "success": row["success"],
        "n": row["n"],
        "rms_cm": None if row["pos_rms_m"]["median"] is None else 100 * row["pos_rms_m"]["median"],
        "aloft_s": row["seconds_aloft"]["median"],
        "decision_ms": row["decision_ms_median"]["median"],
        "cited": False,
    }
    if train_dir:  # each seed's checkpoint nearest these transitions (MBPO's land where flights end)
        walls = []
        for record in Path(train_dir).glob(f"{method.lower()}_seed*.json"):
            checkpoints = json.loads(record.read_text())["checkpoints"]
            nearest = min(checkpoints, key=lambda c: abs(c["transitions"] - int(transitions)))
            walls.append(nearest["wall_s"])
        point["train_min"] = sum(walls) / len(walls) / 60 if walls else None
    return point


def cited_point(method, transitions, successes, n, rms_m, decision_ms, aloft_s) -> dict:
    return {
        "method": method,
        "transitions": int(transitions),
        "success": int(successes),
        "n": int(n),
        "rms_cm": None if rms_m == "-" else 100 * float(rms_m),
        "aloft_s": float(aloft_s),
        "decision_ms": float(decision_ms),
        "cited": True,
    }


def table(points: list[dict]) -> str:
    lines = [
        "| method | real transitions | seeds succeeded [95 % CI] | RMS cm, median of successes | median s aloft | decision ms | training min a seed |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in sorted(points, key=lambda p: (p["method"], p["transitions"])):
        low, high = wilson_interval(p["success"], p["n"])
        cells = [
            p["method"] + (" (cited)" if p["cited"] else ""),
            str(p["transitions"]),
            f"{p['success']}/{p['n']} [{low:.2f}-{high:.2f}]",
            "-" if p["rms_cm"] is None else f"{p['rms_cm']:.2f}",
            "-" if p["aloft_s"] is None else f"{p['aloft_s']:.2f}",
            "-" if p["decision_ms"] is None else f"{p['decision_ms']:.2f}",
            "-" if p.get("train_min") is None else f"{p['train_min']:.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def first_reached(points: list[dict]) -> dict[str, int | None]:
    """Per method: the fewest transitions at which it succeeded on >= FIRST of its seeds (None: never)."""
    reached: dict[str, int | None] = {}
    for p in sorted(points, key=lambda p: p["transitions"]):
        reached.setdefault(p["method"], None)
        if reached[p["method"]] is None and p["success"] >= FIRST * p["n"]:
            reached[p["method"]] = p["transitions"]
    return reached


def plot(points: list[dict], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    methods = sorted({p["method"] for p in points})
    for index, method in enumerate(methods):
        mine = sorted((p for p in points if p["method"] == method), key=lambda p: p["transitions"])
        colour = f"C{index}"
        dodge = 10 ** (DODGE * (index - (len(methods) - 1) / 2))  # methods at one budget side by side
        x = [p["transitions"] * dodge for p in mine]
        rates = [p["success"] / p["n"] for p in mine]
        bounds = [wilson_interval(p["success"], p["n"]) for p in mine]
        errors = [[r - b[0] for r, b in zip(rates, bounds)], [b[1] - r for r, b in zip(rates, bounds)]]
        face = "none" if mine[0]["cited"] else colour
        top.errorbar(x, rates, yerr=errors, fmt="o-", color=colour, mfc=face, capsize=3, label=method)
        aloft = [(p["transitions"] * dodge, p["aloft_s"]) for p in mine if p["aloft_s"] is not None]
        if aloft:
            bottom.plot(*zip(*aloft), "o-", color=colour, mfc=face, label=method)
    top.set_ylabel("seeds succeeded (Wilson 95 %)")
    top.set_ylim(-0.05, 1.05)
    top.axhline(FIRST, color="grey", linestyle=":", linewidth=1)
    top.legend(fontsize=8)
    bottom.set_ylabel("median s aloft (first flight)")
    bottom.set_yscale("log")
    bottom.set_xlabel("real-environment transitions (methods at one budget drawn side by side)")
    bottom.set_xscale("log")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out, dpi=110)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--point", action="append", default=[], help="METHOD:TRANSITIONS:RESULTS[:DIR]")
    parser.add_argument(
        "--cited", action="append", default=[], help="METHOD:TRANSITIONS:SUCC:N:RMS_M:MS:ALOFT_S"
    )
    parser.add_argument("--out", type=Path, required=True, help="the PNG")
    parser.add_argument("--title", default="Crazyflie hover, report seeds")
    args = parser.parse_args(argv)
    try:
        points = [study_point(*text.split(":")) for text in args.point]
        points += [cited_point(*text.split(":")) for text in args.cited]
    except (OSError, ValueError, TypeError, KeyError, IndexError) as error:
        print(f"sample_efficiency: error: {error}", file=sys.stderr)
        return 2
    print(table(points))
    print("\nfirst >= 80 % of seeds:", first_reached(points))
    plot(points, args.out, args.title)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
