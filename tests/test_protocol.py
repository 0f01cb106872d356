"""The evaluation protocol (docs/protocol.md): disjoint tuning and report seeds, studies and comparisons
on the report seeds by default, rates with Wilson intervals, diverged seeds counted as failures, and a
paired bootstrap that tells a real difference from none."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rounding import sum_rounding

from mjlearn.cli import build_parser
from mjlearn.cli.study import study_from_args
from mjlearn.errors import ConfigError
from mjlearn.evaluation.statistics import Z_95, paired_bootstrap, success_summary, wilson_interval
from mjlearn.experiments.compare import cells as compare_cells
from mjlearn.experiments.config import CompareConfig, RunConfig
from mjlearn.experiments.protocol import REPORT_SEEDS, TUNING_SAMPLE, TUNING_SEEDS, parse_seeds, seed_set
from mjlearn.experiments.study import StudyConfig, cells
from mjlearn.experiments.study_table import markdown_table, summarise


def _wilson(k: int, n: int) -> tuple[float, float]:
    """The Wilson score interval, written out from its definition (Wilson 1927)."""
    p, z2 = k / n, Z_95**2
    centre = (k + z2 / 2) / (n + z2)
    half = Z_95 * math.sqrt(n) / (n + z2) * math.sqrt(p * (1 - p) + z2 / (4 * n))
    return centre - half, centre + half


@pytest.mark.parametrize("k", [0, 5, 10])
def test_wilson_interval_of_ten_trials_matches_the_formula(k):
    expected = _wilson(k, 10)
    assert wilson_interval(k, 10) == pytest.approx(expected, abs=1e-12)
    # the closed forms at the ends: 0/n reaches z^2 / (n + z^2), n/n starts at n / (n + z^2)
    assert wilson_interval(0, 10)[1] == pytest.approx(Z_95**2 / (10 + Z_95**2), abs=1e-12)
    assert wilson_interval(10, 10)[0] == pytest.approx(10 / (10 + Z_95**2), abs=1e-12)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)  # the tabulated value


def test_report_seeds_are_disjoint_from_every_seed_a_default_may_be_tuned_on():
    assert len(REPORT_SEEDS) >= 20 and not set(REPORT_SEEDS) & set(TUNING_SEEDS)
    assert set(TUNING_SAMPLE) <= set(TUNING_SEEDS) and set(range(10)) <= set(TUNING_SEEDS)
    # a run's streams sit at its seed plus multiples of 10**4: no two seeds of either set share one
    assert max(REPORT_SEEDS) - min(TUNING_SEEDS) < 10_000


def test_seeds_are_a_set_a_count_or_a_list():
    assert parse_seeds("report") == tuple(REPORT_SEEDS) and parse_seeds("tuning") == tuple(range(10))
    assert parse_seeds("3") == (0, 1, 2) and parse_seeds("3", first=7) == (7, 8, 9)  # as before
    assert parse_seeds("0,3,5-7") == (0, 3, 5, 6, 7)
    assert seed_set(parse_seeds("report")) == "report" and seed_set((0, 3)) == "tuning"
    assert seed_set((0, 1000)) == "mixed" and seed_set((5000,)) == "other"
    for text, first, gist in [
        ("0", None, "--seeds must be >= 1, got 0"),
        ("1-3,2", None, "seed 2 is given twice"),
        ("5-3", None, "runs backwards"),
        ("1,,2", None, "expects report, tuning, a count N"),
        ("report", 4, "--seed 4 with --seeds report"),
        ("1000", None, "a count of 1000 runs, not seed 1000: for that seed write --seeds 1000-1000"),
    ]:
        with pytest.raises(ConfigError, match=gist):
            parse_seeds(text, first)


def test_study_and_compare_fly_the_report_seeds_by_default():
    study = study_from_args(build_parser().parse_args(["study", "--vary", "model=lstsq,oracle"]))
    assert study.seeds == tuple(REPORT_SEEDS) and StudyConfig().seeds == tuple(REPORT_SEEDS)
    assert {c.seed for c in cells(study)} == set(REPORT_SEEDS)
    tuned = study_from_args(build_parser().parse_args(["study", "--seeds", "tuning"]))
    assert tuned.seeds == tuple(TUNING_SAMPLE)
    counted = study_from_args(build_parser().parse_args(["study", "--seed", "4", "--seeds", "2"]))
    assert counted.seeds == (4, 5)  # a count still counts from --seed
    args = build_parser().parse_args(["compare", "--robots", "crazyflie", "--models", "lstsq"])
    config = CompareConfig(robots=("crazyflie",), models=("lstsq",), planners=("random",))
    names = [c.name for c in compare_cells(config, parse_seeds(args.seeds))]
    assert {n.rpartition("-seed")[2] for n in names} == {str(s) for s in REPORT_SEEDS}


def _record(seed: int, **metrics) -> dict:
    """A study cell's record as `records` writes it (a 2 s hover of the Crazyflie)."""
    flown = {"seconds_aloft": 2.0, "data_seconds": 10.0, "end_reason": "time_limit", **metrics}
    return {
        "name": f"c{seed}",
        "axes": {"model": "mlp"},
        "seed": seed,
        "explore_seconds": 10.0,
        "metrics": flown,
    }


def test_a_diverged_seed_counts_in_n_and_as_a_failure_never_dropped():
    nan = float("nan")
    rows = summarise(
        [
            _record(0, success=True, pos_rms_m=0.01, tilt_rms_rad=0.01),
            _record(1, success=True, pos_rms_m=0.03, tilt_rms_rad=0.02),
            _record(2, success=True, pos_rms_m=nan, tilt_rms_rad=0.01),  # "succeeded" on a NaN RMS
            _record(3, success=False, end_reason="physics_divergence", pos_rms_m=nan, tilt_rms_rad=nan),
        ]
    )
    (row,) = rows
    assert (row["n"], row["seeds"], row["success"], row["nonfinite"]) == (4, 4, 2, 2)
    assert row["failures"] == {"nonfinite": 1, "physics_divergence": 1}
    assert row["success_rate"] == 0.5 and row["success_ci95"] == pytest.approx(list(_wilson(2, 4)))
    assert row["rms_median"] == pytest.approx(0.02) and row["rms_iqr"] == pytest.approx([0.015, 0.025])
    study = StudyConfig(base=RunConfig(video=False), seeds=4)
    line = markdown_table(study, rows).splitlines()[2]
    assert line.startswith("| 2/4 | 0.15-0.85 | 2.00 [1.50, 2.50] |")
    assert line.endswith("| nonfinite 1, physics_divergence 1 |")
    assert success_summary([]) == {"n": 0, "success": 0, "success_rate": None, "success_ci95": [0.0, 1.0]}


def test_the_paired_bootstrap_finds_a_known_shift_and_not_a_missing_one():
    rng = np.random.default_rng(7)
    base = rng.normal(0.03, 0.01, size=20)  # 20 seeds' RMS of method B, metres
    noise = rng.normal(0, 0.002, size=20)
    noise -= noise.mean()  # the seeds' differences then average exactly the shift put in
    shifted = {s: base[s] + 0.005 + noise[s] for s in range(20)}  # A: 5 mm worse on every seed, paired
    same = {s: base[s] + noise[s] for s in range(20)}  # A: B plus noise, no shift
    b = dict(enumerate(base))
    worse = paired_bootstrap(shifted, b, seed=1)
    # a mean of 20 paired differences of values under 0.1 m: Higham's bound on its rounding
    assert worse["difference"] == pytest.approx(0.005, abs=sum_rounding(list(shifted.values()), 2 * 20))
    assert worse["excludes_zero"] and 0 < worse["ci95"][0] < 0.005 < worse["ci95"][1]
    assert worse["n"] == 20 and worse == paired_bootstrap(shifted, b, seed=1)  # seeded: it repeats
    level = paired_bootstrap(same, b, seed=1)
    assert not level["excludes_zero"] and level["ci95"][0] < 0 < level["ci95"][1]
    with pytest.raises(ConfigError, match="the same seeds"):
        paired_bootstrap(same, {**b, 99: 0.0})
    with pytest.raises(ConfigError, match="non-finite"):
        paired_bootstrap({**same, 3: float("nan")}, b)
