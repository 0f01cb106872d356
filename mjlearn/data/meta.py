"""What a dataset records about itself: one typed record, written into the file as JSON.

Every module that builds or reads a dataset's metadata goes through `DatasetMeta`, so a key is
spelled in one place. Fields a producer has nothing for keep their defaults; anything a producer
records beyond these fields (an importer's source file, say) goes into `extra`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Protocol

from mjlearn.errors import DatasetError
from mjlearn.robots.digest import RobotIdentity
from mjlearn.robots.state import STATE_NAMES, STATE_UNITS


def thrust_names(n: int) -> tuple[str, ...]:
    """The action columns of simulated data on a robot with `n` actuators: thrust_1 .. thrust_n (N)."""
    return tuple(f"thrust_{i}" for i in range(1, n + 1))


THRUST_NAMES = thrust_names(4)  # simulated actions of a four-actuator robot: thrusts in newtons
NEWTONS = "N"  # the action unit of simulated data, and the one MPC, the mixer and the MJCF expect

# The kind each stored field must have (a hostile or damaged file is refused before use).
_NUMBER = (int, float)
_KINDS: dict[str, tuple[type, ...]] = {
    "robot": (str,),
    "robot_digest": (str,),
    "robot_file": (str,),
    "control_dt": _NUMBER,
    "physics_dt": (*_NUMBER, type(None)),
    "task": (str, type(None)),
    "controller": (str, type(None)),
    "controller_config": (dict,),
    "observation": (dict,),
    "seed": (int, type(None)),
    "collect_config": (dict,),
    "interrupted": (bool,),
    "collect_report": (dict,),
    "mjlearn_version": (str,),
    "extra": (dict,),
}
_STRING_LISTS = ("variables", "units", "state_variables")
_LIST_ITEMS = {  # what each list's items may be (default: names or null)
    **{key: ((str,), "names") for key in _STRING_LISTS},
    **{key: ((str,), "names") for key in ("action_names", "channels", "channel_units")},
    "physics_draws": ((dict, type(None)), "physics draws (objects or null)"),
    "action_range": ((int, float), "numbers"),
    "flights": ((int,), "flight numbers"),
}


class Observing(Protocol):
    """What a sensor model tells the metadata of the data it observed (mjlearn.sim.sensors.ObservationModel)."""

    variables: tuple[str, ...]
    units: tuple[str, ...]

    def config(self) -> dict: ...


@dataclass(frozen=True)
class DatasetMeta:
    """Metadata of a `Dataset` (see mjlearn.data.dataset for the file layout)."""

    robot: str = ""  # robot name (its MJCF file stem)
    robot_digest: str = ""  # the robot's MJCF digest (mjlearn.robots.digest); "" where unknown
    robot_file: str = ""  # the robot's MJCF file when the data were made; "" where unknown
    control_dt: float = 0.0  # seconds per control step (one transition)
    physics_dt: float | None = None  # seconds per physics step, for simulated data
    task: str | None = None  # task whose initial states and termination the episodes used
    variables: tuple[str, ...] = STATE_NAMES  # names of the observation columns
    units: tuple[str, ...] = STATE_UNITS  # their units
    state_variables: tuple[str, ...] = STATE_NAMES  # names of the ground-truth state columns
    controller: str | None = None  # what chose the actions (an exploration controller, "mpc", ...)
    controller_config: dict = field(default_factory=dict)  # its settings (sigma, planner, ...)
    observation: dict = field(default_factory=dict)  # the sensor model (set, noise, rate)
    seed: int | None = None  # base seed of the collection
    collect_config: dict = field(default_factory=dict)  # the collection's full config
    # stopped (Ctrl-C, memory running out) before all the episodes asked for were flown
    interrupted: bool = False
    # what a collection asked for and gathered: episodes_requested, episodes_gathered, stopped_by
    collect_report: dict = field(default_factory=dict)
    end_reasons: tuple[str | None, ...] = ()  # how each episode ended (None where unknown)
    physics_draws: tuple[dict | None, ...] = ()  # each episode's physics factors relative to the robot
    # file (mass, inertia, thrust_gain and motor_tau per motor; mjlearn.robots.variation); () when the
    # robot randomises nothing, None for an episode where unknown
    sources: tuple[str | None, ...] = ()  # controllers of concatenated datasets, in order
    mjlearn_version: str = ""  # the mjlearn that wrote the data
    action_names: tuple[str, ...] = THRUST_NAMES  # names of the action columns
    action_unit: str = NEWTONS  # their unit: "N" (thrusts) or a log's own ("pwm"); see `actions_in_newtons`
    action_range: tuple[float, float] | None = None  # declared range of the actions in their unit
    channels: tuple[str, ...] = ()  # extra per-row inputs a model may take (an imported log's dt, vbat)
    channel_units: tuple[str, ...] = ()  # their units
    flights: tuple[int, ...] = ()  # flight of each episode (empty: every episode is its own flight)
    source_file: str | None = None  # an imported log's file name
    source_sha256: str | None = None  # its SHA-256
    source_format: str | None = None  # its format (mjlearn import --format)
    import_options: dict = field(default_factory=dict)  # the import's options (units, dt, ...)
    import_report: dict = field(default_factory=dict)  # what the import found: rows dropped and why, ...
    extra: dict = field(default_factory=dict)  # anything else a producer records

    def __post_init__(self) -> None:
        if len(self.units) != len(self.variables):
            raise DatasetError(
                f"dataset metadata has {len(self.variables)} variables but {len(self.units)} units"
            )
        if len(self.channel_units) != len(self.channels):
            raise DatasetError(
                f"dataset metadata has {len(self.channels)} channels but {len(self.channel_units)} units"
            )
        if not self.action_names:
            raise DatasetError("dataset metadata must name its action columns (one per actuator), got none")
        if self.action_range is not None and not (
            len(self.action_range) == 2 and self.action_range[0] < self.action_range[1]
        ):
            raise DatasetError(f"action_range must be (low, high) with low < high, got {self.action_range!r}")

    @classmethod
    def made_on(
        cls,
        robot: RobotIdentity,
        control_dt: float,
        physics_dt: float | None = None,
        observer: Observing | None = None,
        **fields,
    ) -> DatasetMeta:
        """The metadata of data made on `robot`, stamped the same way by every producer (collection,
        flights, importers, benchmarks): the robot's name, MJCF digest and file ("" where unknown, as for
        real logs), the control and physics periods, and with `observer` the observation columns, their
        units and the sensor model's settings. `fields`: the rest of what the producer records.

        Raises DatasetError for fields that do not fit together (see __post_init__)."""
        observed = {}
        if observer is not None:
            observed = {
                "variables": observer.variables,
                "units": observer.units,
                "observation": observer.config(),
            }
        return cls(
            robot=robot.name,
            robot_digest=robot.digest,
            robot_file=robot.file,
            control_dt=control_dt,
            physics_dt=physics_dt,
            **observed,
            **fields,
        )

    @property
    def actions_in_newtons(self) -> bool:
        """Whether the actions are thrusts in newtons (what MPC, the mixer and the MJCF work in)."""
        return self.action_unit == NEWTONS

    def require_newtons(self, consumer: str) -> None:
        """Raise DatasetError unless the actions are thrusts in newtons; `consumer` says who needs them."""
        if not self.actions_in_newtons:
            low_high = "" if self.action_range is None else f" in {list(self.action_range)}"
            raise DatasetError(
                f"{consumer} needs actions that are thrusts in newtons; these data's actions are "
                f"{self.action_unit}{low_high} ({', '.join(self.action_names)}); use data whose actions "
                "are thrusts (simulated data), or a model that maps them to thrust (physics, residual)"
            )

    @property
    def robot_identity(self) -> RobotIdentity:
        """The robot the data were made on (name, MJCF digest, file)."""
        return RobotIdentity(self.robot, self.robot_digest, self.robot_file)

    def replace(self, **changes) -> DatasetMeta:
        """A copy with `changes` applied."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        """Plain JSON types, in field order (what a dataset file stores)."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)
        }

    @classmethod
    def from_json(cls, values: dict, source: str = "dataset") -> DatasetMeta:
        """From a stored record; unknown keys are kept in `extra` (newer producers may add some).

        Raises DatasetError when a field has the wrong kind of value.
        """
        if not isinstance(values, dict):
            raise DatasetError(f"{source}: metadata must be a JSON object, got {type(values).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        known = {k: v for k, v in values.items() if k in names}
        for key, kinds in _KINDS.items():
            value = known.get(key)
            if key in known and (
                not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds)
            ):
                raise DatasetError(f"{source}: metadata {key!r} has the wrong type: {known[key]!r}")
        extra = {**known.pop("extra", {}), **{k: v for k, v in values.items() if k not in names}}
        for key in (*_LIST_ITEMS, "end_reasons", "sources"):
            if known.get(key) is None:  # absent, or an action_range of None
                continue
            if not isinstance(known[key], (list, tuple)):
                raise DatasetError(f"{source}: metadata {key!r} must be a list, got {known[key]!r}")
            allowed, what = _LIST_ITEMS.get(key, ((str, type(None)), "names or null"))
            if not all(isinstance(v, allowed) and not isinstance(v, bool) for v in known[key]):
                raise DatasetError(f"{source}: metadata {key!r} must be a list of {what}, got {known[key]!r}")
            known[key] = tuple(known[key])
        control_dt = known.get("control_dt", 0.0)
        if not (control_dt == control_dt and 0 <= control_dt < float("inf")):
            raise DatasetError(
                f"{source}: metadata control_dt must be a finite number >= 0, got {control_dt!r}"
            )
        try:
            return cls(**known, extra=extra)
        except TypeError as error:
            raise DatasetError(f"{source}: metadata does not fit ({error})") from None
