"""The evaluation protocol's seeds (docs/protocol.md): where defaults may be tuned, where results are reported.

Every default mjlearn ships (planner, horizon, cost weights, exploration budget, filter) was chosen on
tables over seeds 0-9; a number measured on the seeds it was tuned on says how well it was fitted, not how
well it flies. So the seeds are split in two disjoint sets: tune on TUNING_SEEDS only, report on
REPORT_SEEDS, on which no default was chosen. `mjlearn study` and `mjlearn compare` fly the report seeds
unless told otherwise (`--seeds tuning`, `--seeds N`, `--seeds 0,3,5-9`).

A run derives every random stream from its seed, through numpy's SeedSequence or offsets that are
multiples of 10**4 (a policy's training): distinct seeds less than 10**4 apart never share a stream,
so no report seed's episode is a tuning seed's.
"""

from __future__ import annotations

from mjlearn.errors import ConfigError, check_seed

TUNING_SEEDS = range(0, 1000)  # tune here: every default so far was chosen on seeds 0-9
REPORT_SEEDS = range(1000, 1020)  # report here: no default was chosen on any of them
TUNING_SAMPLE = range(0, 10)  # what `--seeds tuning` flies: the seeds the defaults were chosen on
SEED_SETS = {"report": REPORT_SEEDS, "tuning": TUNING_SAMPLE}  # the names --seeds takes
DEFAULT_SEEDS = "report"
MAX_COUNT = 100  # a larger count is far more likely a seed typed as a count (--seeds 1000) than a study


def parse_seeds(text: str, first: int | None = None) -> tuple[int, ...]:
    """`--seeds`: a set's name (report, tuning), a count N <= MAX_COUNT (seeds from `first`, 0 when None,
    as before), or a list of seeds and inclusive ranges (`0,3,5-9`). `first` is --seed when the user gave it, which
    only a count counts from. Raises ConfigError for anything else, a repeated seed, or a --seed
    that a name or list would ignore."""
    text = text.strip()
    if text.isdigit():
        return _count(int(text), 0 if first is None else first)
    if first is not None:
        raise ConfigError(
            f"--seed {first} with --seeds {text}: --seed is where a count --seeds N starts; "
            "list the seeds instead (--seeds 0,3,5-9)"
        )
    if text.lower() in SEED_SETS:
        return tuple(SEED_SETS[text.lower()])
    seeds: dict[int, None] = {}  # ordered, with a set's lookup
    for item in text.split(","):
        for seed in _expand(item.strip(), text):
            if seed in seeds:
                raise ConfigError(f"--seeds {text}: seed {seed} is given twice")
            seeds[seed] = None
    return tuple(seeds)


def _count(count: int, start: int) -> tuple[int, ...]:
    if count < 1:
        raise ConfigError(f"--seeds must be >= 1, got {count}")
    if count > MAX_COUNT:
        raise ConfigError(
            f"--seeds {count} is a count of {count} runs, not seed {count}: for that seed write "
            f"--seeds {count}-{count}; for that many seeds give the range (--seeds {start}-{start + count - 1})"
        )
    check_seed(start + count - 1, "--seed + --seeds - 1")
    return tuple(range(start, start + count))


def _expand(item: str, text: str) -> range:
    low, dash, high = item.partition("-")
    if not low.isdigit() or (dash and not high.isdigit()):
        raise ConfigError(
            f"--seeds expects report, tuning, a count N or seeds and ranges like 0,3,5-9, got {text!r}"
        )
    first, last = int(low), int(high) if dash else int(low)
    if last < first:
        raise ConfigError(f"--seeds {text}: range {item} runs backwards")
    check_seed(last, "--seeds")
    return range(first, last + 1)


def seed_set(seeds) -> str:
    """Which set the seeds lie in: "report", "tuning", "mixed" (some of each) or "other"."""
    seeds = set(seeds)
    if seeds and seeds <= set(REPORT_SEEDS):
        return "report"
    if seeds and all(s in TUNING_SEEDS for s in seeds):
        return "tuning"
    if any(s in REPORT_SEEDS for s in seeds) and any(s in TUNING_SEEDS for s in seeds):
        return "mixed"
    return "other"
