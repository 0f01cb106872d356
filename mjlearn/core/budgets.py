"""Budgets: every size a user or a file sets is checked, before any work, against a sane range and
against the memory the work it asks for would take.

Two checks, each refusing with a ConfigError (exit 2) that names the field, its value and the limit:
- `check_sizes(config, owner)`: every count a config holds (network width and depth, ensemble members,
  planner samples and horizon, episodes, steps, ...) is a whole number within SIZE_LIMITS: far beyond
  what any study here uses, far below what overflows or could never be allocated. Every config class
  calls it from its validation.
- `check_memory(needs)`: each `Need`, an estimate of what one part of the work holds at once, against
  `available_memory()`. The estimates are this module's arithmetic (`training_need`, `planner_need`,
  `data_need`, `flight_needs`), applied by each config class to what it knows: a model config's
  `memory_needs` (its fit), a policy trainer's (its training), a collection's (`collect`) and a run's
  (`mjlearn.experiments.run_budget`: exploration, fit, planner, policy, flights).

The estimates count the big arrays (parameters, their gradients and optimiser state, a batch's
activations, candidate trajectories, recorded data) and the copies every such step makes, not
Python's or the libraries' overheads: they aim at what the work needs at least, so that a refusal is
no false alarm, and work that passes can still run out. Then the CLI says so in one line and exits 4
(`allocation_failure`), and a collection keeps what it flew (`AddressReserve`).

This module imports nothing of mjlearn's but its errors, and nothing heavy: every layer reads it.
"""

from __future__ import annotations

import dataclasses
import math
import mmap
import numbers
import os
import re
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from mjlearn.errors import ConfigError

# The largest value each count may take, whichever config holds it (a model's, a policy's, a
# planner's, a collection's or a run's), and what it counts.
SIZE_LIMITS: dict[str, tuple[int, str]] = {
    "hidden": (65_536, "units per hidden layer"),
    "layers": (64, "hidden layers"),
    "members": (1_024, "ensemble members"),
    "history": (1_000, "past steps"),
    "action_delay": (1_000, "control steps"),
    "batch_size": (10**7, "rows per step"),
    "max_points": (100_000, "kept training points"),
    "hyper_points": (100_000, "training points"),
    "chunk": (10**6, "rows per block"),
    "substeps": (10_000, "steps per control step"),
    "threads": (4_096, "threads"),
    "samples": (10**7, "candidates per iteration"),
    "horizon": (100_000, "control steps"),
    "elites": (10**7, "candidates"),
    "iterations": (10**6, "rounds"),
    "rounds": (10_000, "rounds"),
    "rollouts": (10**6, "rollouts"),
    "rollout_steps": (10**7, "control steps"),
    "steps": (10**8, "steps"),
    "expert_samples": (10**7, "candidates"),
    "episodes": (10**7, "episodes"),
    "eval_episodes": (10_000, "flights"),
    "explore_episodes": (10**7, "episodes"),
    "explore_steps": (10**8, "control steps"),
    "offset_window": (10**6, "control steps"),
    "oracle_physics_steps": (10_000, "steps per control step"),
    "sim_threads": (4_096, "threads"),
    "torch_threads": (4_096, "threads"),
    "fps": (1_000, "frames per second"),
    "width": (8_192, "pixels"),
    "height": (8_192, "pixels"),
}
FLOAT32, FLOAT64 = 4, 8  # bytes per value
MAX_COUNTED_STEPS = 10**15  # control steps a flight's estimate may count (far past any memory)
STATE_COLUMNS = 12  # a dataset's ground-truth state columns, beside the observations and 4 actions
TRAINING_COPIES = 5  # a network's weights, gradients, Adam's two moments and the best epoch's copy
ACTIVATION_COPIES = 3  # a layer's output, its activation and the gradient of either
CANDIDATE_COPIES = 4  # a planner's noise, actions, clipped actions and predicted states
DATA_COPIES = 3  # recorded episodes, the dataset they make and the transitions a fit reads


@dataclass(frozen=True)
class Need:
    """What one part of the work holds in memory at once, and the fields that set it."""

    field: str  # the fields, as the user names them ("model hidden x layers")
    value: str  # their values ("65536 x 64")
    bytes: float  # the estimate
    what: str  # what holds it ("the network's weights, gradients and Adam state")


def check_sizes(config, owner: str = "") -> None:
    """Raise ConfigError unless each field of the dataclass `config` named in SIZE_LIMITS is None or
    a whole number no larger than its limit; `owner` ("policy", "planner") prefixes the field's name."""
    for field in dataclasses.fields(config):
        if field.name not in SIZE_LIMITS:
            continue
        value = getattr(config, field.name)
        if value is None:
            continue
        limit, unit = SIZE_LIMITS[field.name]
        name = f"{owner} {field.name}".strip()
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"{name} must be a whole number, got {value!r}")
        if value > limit:
            raise ConfigError(f"{name} = {value} is out of range: at most {limit:,} {unit}")


def available_memory() -> int | None:
    """Bytes this process may still allocate: the kernel's MemAvailable (else the free physical pages),
    within the room left under its cgroup's memory.max where one is set; None where unknown."""
    free = _meminfo_available()
    if free is None:
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            free = None
    room = _cgroup_room()
    known = [v for v in (free, room) if v is not None]
    return min(known) if known else None


def _meminfo_available() -> int | None:
    try:
        text = Path("/proc/meminfo").read_text()
    except OSError:
        return None
    match = re.search(r"^MemAvailable:\s+(\d+) kB", text, re.MULTILINE)
    return int(match[1]) * 1024 if match else None


def _cgroup_room() -> int | None:
    """memory.max - memory.current of this process's cgroup (v2); None without a limit."""
    try:
        line = next(v for v in Path("/proc/self/cgroup").read_text().splitlines() if v.startswith("0::"))
        folder = Path("/sys/fs/cgroup") / line[3:].lstrip("/")
        limit = (folder / "memory.max").read_text().strip()
        used = int((folder / "memory.current").read_text())
    except (OSError, StopIteration, ValueError):
        return None
    return max(0, int(limit) - used) if limit.isdigit() else None


def describe_bytes(value: float) -> str:
    """1.5 GiB, 300 MiB, 12 KiB: a size for a message."""
    for unit, scale in (("EiB", 2**60), ("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if value >= scale:
            return f"{value / scale:.3g} {unit}"
    return f"{value / 1024:.3g} KiB"


def check_memory(needs: Iterable[Need], available: int | None = None, where: str = "memory") -> None:
    """Raise ConfigError for the first need above `available` bytes (default: `available_memory()`;
    no check where that is unknown). `where` names what is short ("memory", "disk space on /data")."""
    available = available_memory() if available is None else available
    if available is None:
        return
    for need in needs:
        if need.bytes > available:
            raise ConfigError(
                f"{need.field} = {need.value} needs about {describe_bytes(need.bytes)} of {where} for "
                f"{need.what}, more than the {describe_bytes(available)} available on this machine: "
                "ask for less"
            )


def check_disk(need: Need, path: str | os.PathLike[str]) -> None:
    """Raise ConfigError when `need` exceeds the free space of the file system that will hold `path`."""
    folder = Path(path).absolute().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return  # the output checks say what is wrong with the folder
    check_memory([need], free, f"disk space on {str(folder)!r}")


# -- estimates ---------------------------------------------------------------------------------------
def layer_parameters(n_in: int, n_out: int, hidden: int, layers: int) -> int:
    """Weights and biases of a stack of `layers` hidden layers of `hidden` units from n_in to n_out."""
    sizes = [n_in, *([hidden] * layers), n_out]
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def episode_bytes(steps: int, n_variables: int) -> int:
    """One recorded episode of `steps` control steps: states and observations (steps + 1 rows) and
    4 actions per step, float64."""
    return ((steps + 1) * (STATE_COLUMNS + n_variables) + 4 * steps) * FLOAT64


def data_need(
    field: str, value: str, episodes: int, steps: int, n_variables: int, what: str, copies: int = DATA_COPIES
) -> Need:
    """`copies` of `episodes` recorded episodes of `steps` (DATA_COPIES: recording and fitting)."""
    return Need(field, value, copies * episodes * episode_bytes(steps, n_variables), what)


def training_need(
    field: str, value: str, parameters: int, activations: int, value_bytes: int, what: str
) -> Need:
    """A network's training: its `parameters` (TRAINING_COPIES: weights, gradients, Adam's moments, the
    best epoch's copy) and the `activations` it computes at once (ACTIVATION_COPIES), `value_bytes` each."""
    held = TRAINING_COPIES * parameters + ACTIVATION_COPIES * activations
    return Need(field, value, value_bytes * held, what)


def planner_need(samples: int, horizon: int, n_variables: int, width: int, field: str = "planner") -> Need:
    """One decision: `samples` candidate trajectories of `horizon` steps (CANDIDATE_COPIES of their
    actions and predicted states) and one step of a model of `width` units for every candidate."""
    candidates = CANDIDATE_COPIES * samples * horizon * (4 + STATE_COLUMNS + n_variables) * FLOAT64
    return Need(
        f"{field} samples x horizon",
        f"{samples} x {horizon}",
        candidates + ACTIVATION_COPIES * samples * width * FLOAT32,
        "each decision's candidate actions and predicted states",
    )


def flight_steps(seconds: float, control_dt: float) -> int:
    """Control steps of a flight of `seconds`. Raises ConfigError past MAX_COUNTED_STEPS (a finite but
    huge `seconds` such as 1e308 made an infinite step count); the memory check refuses far less."""
    steps = seconds / control_dt
    if not math.isfinite(steps) or steps > MAX_COUNTED_STEPS:
        raise ConfigError(
            f"seconds = {seconds:g} is out of range: {steps:g} control steps of {control_dt:g} s, "
            f"beyond the {MAX_COUNTED_STEPS:.0e} any estimate counts"
        )
    return max(1, round(steps))


def flight_needs(
    seconds: float, control_dt: float, n_variables: int, flights: int = 1, video: tuple | None = None
) -> list[Need]:
    """The records of `flights` flights of `seconds`, each kept (the one being flown in DATA_COPIES
    copies), and with `video` (fps, width, height) the frames of one, held until it is written."""
    steps = flight_steps(seconds, control_dt)
    field, value = (
        ("flights x seconds", f"{flights} x {seconds:g}") if flights > 1 else ("seconds", f"{seconds:g}")
    )
    copies = DATA_COPIES + flights - 1
    needs = [data_need(field, value, 1, steps, n_variables, "the flights' records", copies)]
    if video is not None:
        fps, width, height = video
        needs.append(
            Need(
                "seconds x fps x width x height",
                f"{seconds:g} x {fps:g} x {width} x {height}",
                seconds * fps * width * height * 3,
                "the video's frames",
            )
        )
    return needs


# -- failures the estimates did not foresee ------------------------------------------------------------
class AddressReserve:
    """Address space held back, to be given back when an allocation fails, so that the work done so far
    can still be assembled and written. Under an address-space limit (ulimit -v), where running out of
    memory is a MemoryError rather than the kernel's OOM kill, the last step (building and writing a
    dataset of everything recorded) needs about as much again as what was recorded; the reserve is a
    read-only private mapping that is never touched, so it uses no memory and commits nothing."""

    def __init__(self) -> None:
        self._map: mmap.mmap | None = None

    @property
    def size(self) -> int:
        return 0 if self._map is None else len(self._map)

    def hold(self, nbytes: int) -> None:
        """Hold at least `nbytes`, growing by doubling; where the machine refuses, keep what is held."""
        if nbytes <= self.size:
            return
        flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_NORESERVE", 0)
        try:
            grown = mmap.mmap(-1, max(nbytes, 2 * self.size), flags=flags, prot=mmap.PROT_READ)
        except (OSError, MemoryError, OverflowError, ValueError):
            return
        self.release()
        self._map = grown

    def release(self) -> None:
        """Give the reserve back (before the step it was held for)."""
        if self._map is not None:
            self._map.close()
            self._map = None


# what allocators say when they fail: torch's CPU allocator ("DefaultCPUAllocator: can't allocate
# memory"), its CUDA one ("CUDA out of memory"), MuJoCo's FatalError ("Could not allocate memory")
_ALLOCATOR_FAILED = re.compile(
    r"(can't|cannot|could not|unable to|failed to) allocate|not enough memory|out of memory", re.IGNORECASE
)
_TRIED = re.compile(r"allocate\s+(\d+) bytes")  # torch's CPU allocator
_NUMPY_TRIED = re.compile(r"Unable to allocate ([\d.]+ [KMGTPE]?i?B)")  # numpy's _ArrayMemoryError


def allocation_failure(error: BaseException) -> str | None:
    """For a failed allocation (MemoryError, numpy's among them, torch's OutOfMemoryError, or any
    library's error saying its allocator failed), what it tried to allocate, in words ("" where it does
    not say); None for any other error."""
    text = str(error)
    if not isinstance(error, MemoryError) and not (
        isinstance(error, Exception) and _ALLOCATOR_FAILED.search(text)
    ):
        return None
    if match := _TRIED.search(text):
        return f"{describe_bytes(int(match[1]))} at once"
    return f"{match[1]} at once" if (match := _NUMPY_TRIED.search(text)) else ""
