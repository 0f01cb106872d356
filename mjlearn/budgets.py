"""Budgets: every size a user or a file sets is checked, before any work, against a sane range and
against the memory the work it asks for would take.

Two checks, each refusing with a ConfigError (exit 2) that names the field, its value and the limit:
- `check_sizes(config, owner)`: every count a config holds (network width and depth, ensemble members,
  planner samples and horizon, episodes, steps, ...) is a whole number within SIZE_LIMITS: far beyond
  what any study here uses, far below what overflows or could never be allocated.
- `check_memory(needs)`: each `Need`, an estimate of what one part of the work holds at once (a
  model's fit, a planner's candidates, a collection's data), against `available_memory()`.

The estimates count the big arrays (parameters, their gradients and optimiser state, a batch's
activations, candidate trajectories, recorded data) and the copies every such step makes, not
Python's or the libraries' overheads: they aim at what the work needs at least, so that a refusal is
no false alarm, and work that passes can still run out. Then the CLI says so in one line and exits 4
(`allocation_failure`), and a collection keeps what it flew (`AddressReserve`).

This module imports nothing heavy (it is read by every config's validation); the estimates that
need a model's or a planner's config import those where they are called.
"""

from __future__ import annotations

import dataclasses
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


def model_needs(config, n_variables: int, n_channels: int = 0, rows: int | None = None) -> list[Need]:
    """What fitting a model of `config` to d = n_variables observations holds at once: a network's
    parameters (TRAINING_COPIES) and a batch's activations, or an exact GP's kernel matrices (of its
    max_points, or of the `rows` transitions where fewer); nothing for closed forms and physics."""
    from mjlearn.models.features import n_features
    from mjlearn.models.gp import GPConfig
    from mjlearn.models.training import NetworkConfig

    if isinstance(config, GPConfig):
        n = config.max_points if rows is None else min(config.max_points, rows)
        hyper, chunk = min(config.hyper_points, n), min(config.chunk, n)
        kernels = n_variables * FLOAT64 * (3 * n * n + 4 * hyper * hyper + 2 * chunk * n)
        return [Need("gp max_points", str(n), kernels, "the GP's kernel matrices and their factors")]
    if not isinstance(config, NetworkConfig):
        return []
    members = getattr(config, "members", 1)
    heads = 2 if hasattr(config, "members") else 1  # an ensemble's members give a mean and a variance
    n_in = n_features(n_variables, min(n_variables, 3), config.history, n_channels)
    weights = members * layer_parameters(n_in, heads * n_variables, config.hidden, config.layers)
    batch = members * config.batch_size * config.hidden * config.layers * ACTIVATION_COPIES
    return [
        Need(
            "model hidden x layers x members",
            f"{config.hidden} x {config.layers} x {members}",
            FLOAT32 * (TRAINING_COPIES * weights + batch),
            "the network's weights, gradients and Adam state and a batch's activations",
        )
    ]


def network_width(config) -> int:
    """Units a model evaluates per row and step (hidden x layers x members; 0 for models without)."""
    from mjlearn.models.training import NetworkConfig

    if not isinstance(config, NetworkConfig):
        return 0
    return config.hidden * config.layers * getattr(config, "members", 1)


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


def policy_needs(network, trainer, n_variables: int, model_width: int, mpc_horizon: int) -> list[Need]:
    """What training a policy (mjlearn.policies) holds at once: its network (float64, TRAINING_COPIES),
    a batch's activations (through the model and every step of the horizon for bptt), and for
    distillation its labels and the labelling MPC's candidates."""
    k = n_variables  # features: at most one per observation variable
    weights = layer_parameters(k, 4, network.hidden, network.layers) + 4 * (k + 1)
    field = f"policy hidden x layers = {network.hidden} x {network.layers}, "
    if hasattr(trainer, "rollout_steps"):  # distillation (DAgger)
        batch = trainer.batch_size * network.hidden * network.layers * ACTIVATION_COPIES
        labels = trainer.rounds * trainer.rollouts * trainer.rollout_steps * (4 + n_variables) * FLOAT64
        expert = planner_need(trainer.expert_samples, mpc_horizon, n_variables, model_width, "labelling MPC")
        return [
            Need(
                field + "batch_size",
                str(trainer.batch_size),
                FLOAT64 * (TRAINING_COPIES * weights + batch),
                "the policy's weights, gradients and Adam state and a batch's activations",
            ),
            Need(
                "policy rounds x rollouts x rollout_steps",
                f"{trainer.rounds} x {trainer.rollouts} x {trainer.rollout_steps}",
                labels,
                "the distillation's labels",
            ),
            dataclasses.replace(expert, bytes=expert.bytes * trainer.rollouts),
        ]
    horizon = trainer.horizon or 2 * mpc_horizon
    per_step = network.hidden * network.layers * FLOAT64 + model_width * FLOAT32 + (4 + n_variables) * FLOAT64
    return [
        Need(
            field + "batch_size x horizon",
            f"{trainer.batch_size} x {horizon}",
            FLOAT64 * TRAINING_COPIES * weights + ACTIVATION_COPIES * trainer.batch_size * horizon * per_step,
            "the policy's weights and Adam state and every step's activations, kept for the gradient",
        )
    ]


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


# -- whole commands ----------------------------------------------------------------------------------
def check_collection(config, out: str | os.PathLike[str] | None = None) -> None:
    """A CollectConfig's sizes, the memory of the data it records (the recorder's episodes and the
    dataset they make) and, with `out`, the disk space of the dataset file. Raises ConfigError."""
    from mjlearn.sensors import ObservationModel

    check_sizes(config)
    d = len(ObservationModel(config.obs).variables)
    field, value = "episodes x steps", f"{config.episodes} x {config.steps}"
    check_memory([data_need(field, value, config.episodes, config.steps, d, "the episodes it records", 2)])
    if out is not None:
        check_disk(data_need(field, value, config.episodes, config.steps, d, "the dataset file", 1), out)


def check_run(config) -> None:
    """A RunConfig's sizes, and for a resolved one (every default filled) the memory of its exploration
    data, flights and video, the model's fit, the planner's decisions and the policy's training.
    Raises ConfigError."""
    from mjlearn.sensors import ObservationModel

    check_sizes(config)
    if config.planner is None or config.explore_episodes is None or config.seconds is None:
        return  # not resolved: RunConfig.resolve() checks the run it resolves to
    robot = config.robot_spec()
    d = len(ObservationModel(config.obs).variables)
    flights = config.iterations + getattr(config, "eval_episodes", 1)  # training rounds' and evaluation's
    video = (config.fps, config.width, config.height) if config.video else None
    exploration = data_need(
        "explore_episodes x explore_steps",
        f"{config.explore_episodes} x {config.explore_steps}",
        config.explore_episodes,
        config.explore_steps,
        d,
        "the exploration data",
    )
    steps = _steps(config.seconds, robot.control_dt)
    rows = config.explore_episodes * config.explore_steps + config.iterations * steps  # the last fit's
    needs = flight_needs(config.seconds, robot.control_dt, d, flights, video)
    check_memory([exploration, *needs, *_learning_needs(config, robot, d, rows)])


def _steps(seconds: float, control_dt: float) -> int:
    return max(1, round(seconds / control_dt))


def flight_needs(
    seconds: float, control_dt: float, n_variables: int, flights: int = 1, video: tuple | None = None
) -> list[Need]:
    """The records of `flights` flights of `seconds` (DATA_COPIES each), and with `video` (fps, width,
    height) the frames of one, held in memory until it is written."""
    steps = _steps(seconds, control_dt)
    field, value = (
        ("flights x seconds", f"{flights} x {seconds:g}") if flights > 1 else ("seconds", f"{seconds:g}")
    )
    needs = [data_need(field, value, flights, steps, n_variables, "the flights' records")]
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


def _learning_needs(config, robot, d: int, rows: int) -> list[Need]:
    """The model's fit, the planner's decisions and the policy's training of a resolved RunConfig."""
    from mjlearn.dynamics import is_oracle
    from mjlearn.models import MODELS, config_from_dict
    from mjlearn.planners import planner_config

    needs, width = [], 0
    if not is_oracle(config.model):
        model = config_from_dict(MODELS[config.model], dict(config.model_options))
        needs += model_needs(model, d, rows=rows)
        width = network_width(model)
    if config.controller in ("lqr", "pid"):
        return needs
    planner = planner_config(config.planner, robot, **dict(config.planner_options))
    if config.controller == "mpc":
        return [*needs, planner_need(planner.samples, planner.horizon, d, width)]
    from mjlearn.policies import policy_configs

    network, trainer = policy_configs(config.controller, dict(config.policy_options))
    return [*needs, *policy_needs(network, trainer, d, width, planner.horizon)]
