"""Argument helpers every verb shares: option lists, thread flags, name lists and seeds.

One convention across verbs: `--model-option KEY=VALUE` / `--planner-option KEY=VALUE` set model and
planner config fields; `--torch-threads` is torch's CPU threads and `--sim-threads` MuJoCo's threads
(the batched collection path, the oracle's rollouts), wherever each applies. `--threads` is kept for one
release, meaning what it meant in that verb, with a deprecation line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from mjlearn.core.settings import declared
from mjlearn.errors import ConfigError
from mjlearn.errors import check_seed as _check_seed


def names(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of names (an empty one, as in "mlp,,lstsq", is refused:
    it is a typo more often than not; so is one given twice)."""
    items = tuple(n.strip() for n in text.split(","))
    if not all(items):
        raise argparse.ArgumentTypeError(
            f"expected a comma-separated list of names, none empty, got {text!r}"
        )
    return distinct(items, text)


def distinct(items: tuple, text: str) -> tuple:
    """The items of a comma list flag, refused (argparse's one line, exit 2) when one repeats: a repeat
    would run the same thing twice and count it twice."""
    repeated = [item for index, item in enumerate(items) if item in items[:index]]
    if repeated:
        raise argparse.ArgumentTypeError(f"{repeated[0]!r} is given twice in {text!r}")
    return items


def check_seed(seed: int, flag: str = "--seed") -> int:
    """Raise ConfigError unless the seed is one numpy accepts after mjlearn's offsets."""
    return _check_seed(seed, flag)


def check_outputs(folder: Path | None, *files: Path) -> None:
    """Before any work: the output folder (if any) and each output file may be written (fileio checks)."""
    from mjlearn.core.fileio import check_output_dir, check_output_file

    if folder is not None:
        check_output_dir(folder)
    for path in files:
        check_output_file(path if folder is None else folder / path)


# The dests of the flags that name files a verb reads: import's FILE, --data, --val-data, --test-data,
# --model (evaluate), --policy, --robot / --robots (a path to an MJCF), --config. A value that is not a
# regular file (a robot's or a model's name) names no input.
INPUT_FLAGS = ("file", "data", "val_data", "test_data", "model", "policy", "robot", "robots", "config")


def input_files(args: argparse.Namespace) -> list[str | os.PathLike[str]]:
    """What the command's input flags name (given on the command line or in its --config): the files
    no output of the command may replace (`mjlearn.core.fileio.protected_inputs`)."""
    paths = []
    for dest in INPUT_FLAGS:
        value = getattr(args, dest, None)
        for item in value if isinstance(value, list | tuple) else [value]:
            if isinstance(item, str | Path):
                paths.append(item)
    return paths


def defaults(config_class) -> argparse.Namespace:
    """A config dataclass's field defaults, without constructing (and so validating) one."""
    return argparse.Namespace(**{f.name: f.default for f in dataclasses.fields(config_class)})


def parse_options(pairs: list[str], flag: str) -> tuple[tuple[str, object], ...]:
    """KEY=VALUE pairs with JSON values where they parse (numbers, booleans), strings otherwise."""
    options = []
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} expects KEY=VALUE, got {pair!r}")
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        options.append((key.replace("-", "_"), parsed))
    return tuple(options)


def add_model_option_flag(parser: argparse.ArgumentParser) -> None:
    """--model-option KEY=VALUE, repeatable, for a verb without a RunConfig (train; run's is a setting)."""
    parser.add_argument(
        "--model-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="model config field (repeatable)",
    )


def add_task_option_flag(parser: argparse.ArgumentParser) -> None:
    """--task-option KEY=VALUE, repeatable, for a verb without a RunConfig (rollout, collect): RunConfig's
    setting, so every verb's help names the same options."""
    from mjlearn.experiments.config import RunConfig  # imported when the verb's parser is built

    add_setting_flags(parser, RunConfig, only=("task_options",))


def add_setting_flags(
    parser: argparse.ArgumentParser,
    config_class: type,
    only: tuple[str, ...] | None = None,
    exclude: tuple[str, ...] = (),
    helps: dict[str, str] | None = None,
    defaults: dict[str, object] | None = None,
) -> None:
    """One flag per declared setting of `config_class` (mjlearn.core.settings), in field order (`only`:
    those fields, in that order), with a verb's own help text or default where `helps` / `defaults`
    name the field: a bool is `--X/--no-X`, KEY=VALUE options repeat, a Literal gives choices."""
    settings = declared(config_class)
    for name in only or [n for n in settings if n not in exclude]:
        item = settings[name]
        flag = dict(help=(helps or {}).get(name, item.spec.help), metavar=item.spec.metavar)
        flag["default"] = (defaults or {}).get(name, item.default)
        if item.kind is bool:
            flag["action"] = argparse.BooleanOptionalAction
        elif item.kind is tuple:
            flag.update(action="append", default=[])
        else:
            flag.update(type=item.kind if item.kind in (int, float) else None, choices=item.choices)
        parser.add_argument(f"--{item.flag}", **{k: v for k, v in flag.items() if v is not None})


def settings_from_args(
    config_class: type, args: argparse.Namespace, only: tuple[str, ...] | None = None
) -> dict[str, object]:
    """The constructor keywords that the flags of `add_setting_flags` (the same `only`; default: every
    setting with a flag in `args`) parsed: KEY=VALUE options parsed (ConfigError for a pair without
    `=`), the rest as given. A flag's dest is its long name with underscores (`model_option`)."""
    settings = declared(config_class)
    values = {}
    for name, item in settings.items():
        dest = item.flag.replace("-", "_")
        if (only is None and hasattr(args, dest)) or (only is not None and name in only):
            value = getattr(args, dest)
            values[name] = parse_options(value, f"--{item.flag}") if item.kind is tuple else value
    return values


def add_thread_flags(
    parser: argparse.ArgumentParser, torch_default: int | None = None, sim_help: str | None = None
) -> None:
    """--torch-threads (when torch_default is given or None-able) and --sim-threads (when sim_help), for
    the verbs without a RunConfig (whose flags are its settings)."""
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=torch_default,
        metavar="N",
        help=f"torch CPU threads (default: {torch_default or 'torch default'})",
    )
    if sim_help:
        parser.add_argument("--sim-threads", type=int, default=None, metavar="N", help=sim_help)


def add_deprecated_threads(parser: argparse.ArgumentParser, meaning: str) -> None:
    """The deprecated --threads, hidden, meaning --torch-threads or --sim-threads (`meaning`: "torch"
    or "sim"), folded into it by resolve_threads."""
    parser.add_argument("--threads", type=int, default=None, help=argparse.SUPPRESS)
    parser.set_defaults(_threads_mean=meaning)


def resolve_threads(args: argparse.Namespace, verb: str) -> None:
    """Fold a deprecated --threads into --torch-threads / --sim-threads (saying so once); check counts."""
    threads = getattr(args, "threads", None)
    if threads is not None:
        meaning = args._threads_mean
        if threads < 1:  # refused in one line, before the deprecation line
            raise ConfigError(f"--threads (now --{meaning}-threads) must be >= 1, got {threads}")
        print(
            f"mjlearn {verb}: --threads is deprecated and will be removed; use --{meaning}-threads",
            file=sys.stderr,
        )
        setattr(args, f"{meaning}_threads", threads)
    for flag in ("torch_threads", "sim_threads"):
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            raise ConfigError(f"--{flag.replace('_', '-')} must be >= 1, got {value}")


# -- config files -------------------------------------------------------------------------------------
# `--config FILE.toml` reads the same fields as the verb's flags (a flag's long name, `-` or `_`, e.g.
# `explore-episodes = 10`); a flag given on the command line overrides the file. `--print-config`
# prints the resolved config the verb would run with (for `run`, what config.json stores) and exits.
# A verb gets both by defining `resolved_config(args) -> dict` (mjlearn.cli adds the flags).
_EXPLICIT = "_explicit_flags"  # namespace attribute: dests given on the command line
_NOT_FROM_FILE = {"help", "debug", "config", "print_config", "threads"}  # dests a file cannot set


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """--config and --print-config; call after every other argument of the verb is added.

    Required flags become required of the flags and the file together (checked in apply_config_file).
    """
    required = []
    for action in parser._actions:
        _track(action)
        if action.required and action.option_strings:
            action.required = False
            required.append(action)
    parser.set_defaults(_required_flags=tuple(required))
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="read flags from a TOML file (same names as the flags; flags given override it, and "
        "KEY=VALUE options merge with it key by key)",
    )
    parser.add_argument(
        "--print-config", action="store_true", help="print the resolved config and exit without running"
    )


def explicit_flags(args: argparse.Namespace) -> set[str]:
    """The dests given on the command line (as opposed to a --config file or the defaults)."""
    return getattr(args, _EXPLICIT, set())


def _track(action: argparse.Action) -> None:
    """Make `action` record on the namespace that it was given on the command line."""
    cls = type(action)
    if getattr(cls, "_tracks_explicit", False):
        return

    def __call__(self, parser, namespace, values, option_string=None):
        namespace.__dict__.setdefault(_EXPLICIT, set()).add(self.dest)
        return cls.__call__(self, parser, namespace, values, option_string)

    action.__class__ = type(cls.__name__, (cls,), {"__call__": __call__, "_tracks_explicit": True})


def config_keys(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """The keys a config file may set for this verb: every long flag without its dashes (the `no-X` of a
    `--X/--no-X` pair too, and each alias) or a positional's dest."""
    keys = {}
    for action in parser._actions:
        if action.dest in _NOT_FROM_FILE or action.help == argparse.SUPPRESS or action.dest.startswith("_"):
            continue
        longs = [s[2:] for s in action.option_strings if s.startswith("--")]
        for key in longs or [action.dest.replace("_", "-")]:
            keys[key] = action
    return keys


def apply_config_file(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Fill the flags not given on the command line from `args.config` (a TOML file), in place.

    Raises ConfigError for a file that is missing, not a regular file, over CONFIG_MAX_BYTES or not
    TOML, an unknown key (naming the valid ones and the file), a flag set twice (`no_video` and
    `no-video`, `terminal-cost` and `no-terminal-cost`) or a value of the wrong kind;
    EnvironmentIOError for a file the machine will not let it read.
    """
    path = getattr(args, "config", None)
    if path is not None:
        _read_config_file(args, parser, path)
    for action in getattr(args, "_required_flags", ()):
        if getattr(args, action.dest) is None:
            raise ConfigError(
                f"{action.option_strings[0]} is required: give it as a flag or in a --config file"
            )


def _load_toml(path: Path) -> dict:
    """The table of a config file: read as a regular file of at most CONFIG_MAX_BYTES (a FIFO would
    hang the read, /dev/zero fill the memory), with every way TOML can fail as a ConfigError."""
    import tomllib

    from mjlearn.core.fileio import CONFIG_MAX_BYTES, read_input

    data = read_input(path, "config file", "a TOML file", ConfigError, CONFIG_MAX_BYTES)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except RecursionError:
        raise ConfigError(f"config file {str(path)!r} nests too deeply to be a config") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, ValueError) as error:  # ValueError: a huge int
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {error}") from None


def _read_config_file(args: argparse.Namespace, parser: argparse.ArgumentParser, path: Path) -> None:
    values = _load_toml(path)
    keys = config_keys(parser)
    explicit = explicit_flags(args)
    given: dict[str, str] = {}  # dest -> the key that set it
    for key, value in values.items():
        action = keys.get(key.replace("_", "-"))
        if action is None:
            raise ConfigError(
                f"unknown key {key!r} in config file {str(path)!r}: expected some of {', '.join(sorted(keys))}"
            )
        if action.dest in given:
            first = given[action.dest]  # the flag as its first key spells it (--no-video, not --video)
            flag = f"--{first.replace('_', '-')}" if action.option_strings else key
            raise ConfigError(
                f"config file {str(path)!r} sets {flag} twice, as {first!r} and {key!r}: keep one"
            )
        given[action.dest] = key
        converted = _convert(action, key, value, path)
        if isinstance(action, argparse.BooleanOptionalAction) and key.replace("_", "-").startswith("no-"):
            converted = not converted  # `no-terminal-cost = true` is --no-terminal-cost
        if action.dest not in explicit:
            setattr(args, action.dest, converted)
        elif action.dest.endswith("_option"):  # KEY=VALUE options merge key by key, the command line's last
            setattr(args, action.dest, [*converted, *getattr(args, action.dest)])


def _convert(action: argparse.Action, key: str, value, path) -> object:
    """A TOML value as the flag would have parsed it."""
    where = f"config file {str(path)!r}: {key}"
    if isinstance(
        action, argparse._StoreTrueAction | argparse._StoreFalseAction | argparse.BooleanOptionalAction
    ):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(action, argparse._AppendAction):  # KEY=VALUE options: a table or a list of strings
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            return value
        if action.dest == "vary":  # an axis's values are a flag's text: no table form
            raise ConfigError(
                f"{where} must be a list of 'FIELD=V1,V2,...' strings (vary = [\"noise=0,0.01\"]), got {value!r}"
            )
        if isinstance(value, dict):
            try:
                return [f"{k}={json.dumps(v)}" for k, v in value.items()]
            except TypeError:  # a TOML date or time: no option takes one
                raise ConfigError(
                    f"{where} must be a table of numbers, strings, booleans or lists of them, got {value!r}"
                ) from None
        raise ConfigError(
            f"{where} must be a table (epochs = 50) or a list of 'KEY=VALUE' strings, got {value!r}"
        )
    if action.nargs in ("*", "+"):
        items = value if isinstance(value, list) else [value]
        return [_scalar(action, item, where) for item in items]
    return _scalar(action, value, where)


def _scalar(action: argparse.Action, value, where: str) -> object:
    kind = action.type
    if isinstance(value, list) and kind is None and value:  # a comma-separated flag (--obs, --noise)
        value = ",".join(str(v) for v in value)
    if isinstance(value, bool) or isinstance(value, dict | list) and kind is not names:
        raise ConfigError(f"{where} must be a single value like the flag's, got {value!r}")
    try:
        if kind is names and isinstance(value, list):
            converted = names(",".join(str(v) for v in value))
        elif kind is int:
            if not isinstance(value, int):
                raise ValueError
            converted = value
        elif kind is float:
            if not isinstance(value, int | float):
                raise ValueError
            converted = float(value)
        elif kind is not None:
            converted = kind(value if isinstance(value, str) else str(value))
        else:
            converted = value if isinstance(value, str) else str(value)
    except argparse.ArgumentTypeError as error:  # the flag's own reason ("... none empty")
        raise ConfigError(f"{where}: {error}") from None
    except (ValueError, TypeError):
        expected = {int: "a whole number", float: "a number"}.get(kind, "a string")
        raise ConfigError(f"{where} must be {expected}, got {value!r}") from None
    if action.choices is not None and converted not in action.choices:
        raise ConfigError(f"{where} must be one of {', '.join(map(str, action.choices))}, got {value!r}")
    return converted


def add_grid_flags(parser: argparse.ArgumentParser) -> None:
    """How a grid of cells runs: --backend, --workers, --address, --resume, --gpus-per-cell, --lockstep."""
    from mjlearn.experiments.grid import BACKENDS

    parser.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray")
    parser.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: all cores)"
    )
    parser.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    parser.add_argument("--resume", action="store_true", help="skip cells already complete in --out")
    parser.add_argument("--gpus-per-cell", type=float, default=0.0, help="Ray GPU resources per cell")
    parser.add_argument(
        "--lockstep",
        choices=("auto", "off"),
        default="auto",
        help="auto: cells that share robot, model class, planner and flight settings fit their models in "
        "one stacked fit where the models stack and fly their evaluation flights together, one batched plan "
        "a step; off: every cell alone, as mjlearn run (default: %(default)s)",
    )


def grid_options(args: argparse.Namespace):
    """The GridOptions the grid flags describe (one torch thread per cell unless --torch-threads)."""
    from mjlearn.experiments.grid import GridOptions

    return GridOptions(
        backend=args.backend,
        workers=args.workers,
        resume=args.resume,
        address=args.address,
        gpus_per_cell=args.gpus_per_cell,
        threads_per_cell=args.torch_threads,
        lockstep=args.lockstep,
        progress=sys.stderr.isatty(),
    )
