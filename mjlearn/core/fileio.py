"""Writing results: atomic files (a file appears under its final name only when complete) and JSON.

Every output of mjlearn goes through `atomic_path` (for writers that need a file name, such as
ffmpeg) or `atomic_write` (for writers that take a handle). Both
- write only over a regular file or where nothing exists (`check_output_file`): a device, a FIFO, a
  symlink or a folder under an output's name is refused, never replaced;
- give the finished file the usual permissions (0666 minus the umask), whatever the temporary had, so
  every output shares one mode;
- remove the temporaries a killed writer left in the same folder (`clean_stale_temporaries`);
- turn an OS error (full disk, read-only file system, permissions) into `EnvironmentIOError` naming the
  path and the reason, and leave the target untouched;
- never write over an input file of the running command (`protected_inputs`): not under its own name,
  another spelling of it, nor a hard link to it.

Every file a user gives mjlearn to read is checked the same way (`check_input_file`, `read_input`):
a regular file (through symlinks), never a folder, FIFO or device, and read with a size cap where
mjlearn reads it whole, so that a FIFO cannot hang a command nor /dev/zero fill its memory.

JSON is strict (`dumps`): NaN and infinities, which strict parsers reject, are written as null, and a
top-level object gains `nonfinite_as_null` listing the keys where that happened.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import math
import os
import re
import socket
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from mjlearn.errors import EnvironmentIOError, OutputPathError

_UMASK = os.umask(0)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK  # the mode of every finished output
PARTIAL_SUFFIX = ".partial"  # temporary files are named .NAME.HOST-PID.XXXX.partial[.ext] beside their target
STALE_AFTER_S = 24 * 3600  # a temporary this old is stale whoever made it (another host, an old mjlearn)
NONFINITE_KEY = "nonfinite_as_null"  # the note strict JSON adds: which keys held NaN or inf
_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
_TAG = re.compile(r"\.(?P<host>[0-9a-f]{8})-(?P<pid>\d+)\.[^.]*" + re.escape(PARTIAL_SUFFIX))
MiB = 1 << 20
CONFIG_MAX_BYTES = MiB  # a config file holds flags: a few hundred bytes, a thousand times that at most
JSON_MAX_BYTES = 64 * MiB  # a record mjlearn wrote (a study cell's metrics): kilobytes, long curves included
_PROTECTED: dict[tuple[int, int], str] = {}  # (device, inode) -> path: the running command's input files


def is_partial(name: str) -> bool:
    """Whether a file name is one of atomic_path's temporary names (never a finished output)."""
    return name.startswith(".") and PARTIAL_SUFFIX in name


def describe_os_error(error: OSError) -> str:
    """The reason of an OS error in words, e.g. 'No space left on device (ENOSPC)'."""
    name = errno.errorcode.get(error.errno or 0)
    reason = error.strerror or str(error)
    return f"{reason} ({name})" if name else reason


def io_error(action: str, path: str | os.PathLike[str], error: OSError) -> EnvironmentIOError:
    """An EnvironmentIOError naming what was tried, on which path, and why it failed."""
    return EnvironmentIOError(f"cannot {action} {str(path)!r}: {describe_os_error(error)}")


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISLNK, "a symlink"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _check_writable_ancestor(path: Path) -> None:
    """The nearest existing ancestor of `path` must be a folder this process may write into."""
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"cannot write {str(path)!r}: {str(ancestor)!r} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        reason = "read-only file system" if _read_only(ancestor) else "permission denied"
        raise EnvironmentIOError(f"cannot write {str(path)!r}: {str(ancestor)!r} is not writable ({reason})")


def _read_only(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _not_regular(mode: int) -> str | None:
    """Why a file of this mode is not an input file ("is a folder", "is a FIFO, not a regular file"),
    or None for a regular file."""
    if stat.S_ISREG(mode):
        return None
    return "is a folder" if stat.S_ISDIR(mode) else f"is {_kind(mode)}, not a regular file"


def missing_input(path: str | os.PathLike[str]) -> str:
    """Why `path` cannot be read as an input file, for a message: "is a folder", "is a FIFO, not a
    regular file" (a device, a socket), "does not exist" or why it cannot be looked at."""
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return "does not exist"
    except OSError as error:
        return f"cannot be looked at ({describe_os_error(error)})"
    except ValueError:  # a NUL byte in the name
        return "is not a valid path"
    return _not_regular(mode) or "changed while mjlearn looked at it"


def check_input_file(path: str | os.PathLike[str], kind: str, expected: str, error: type[Exception]) -> Path:
    """`path`, when it names a regular file (through symlinks), for readers that open it themselves
    (numpy, torch, MuJoCo). Raises `error` ("{kind} 'x' is a FIFO, not a regular file: expected
    {expected}") for anything else: nothing there, a folder, a FIFO, a device."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{kind} {str(path)!r} {missing_input(path)}: expected {expected}")
    return path


def read_input(
    path: str | os.PathLike[str], kind: str, expected: str, error: type[Exception], max_bytes: int
) -> bytes:
    """The bytes of the input file at `path`, which must be a regular file of at most `max_bytes`.

    The file is looked at before it is opened and again on the open handle (opened without blocking,
    so a FIFO swapped in between cannot hang the read), and never read past `max_bytes` + 1, so a file
    growing as it is read cannot fill the memory either. Raises `error` for anything but a regular
    file, or a larger one; EnvironmentIOError when the machine refuses (permissions).
    """
    path = check_input_file(path, kind, expected, error)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as problem:
        raise io_error("read", path, problem) from None
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(handle.fileno())
        why = _not_regular(info.st_mode)
        if why is not None:  # something else swapped in after the first look
            raise error(f"{kind} {str(path)!r} {why}: expected {expected}")
        data = handle.read(max_bytes + 1) if info.st_size <= max_bytes else b""
    if info.st_size > max_bytes or len(data) > max_bytes:
        raise error(
            f"{kind} {str(path)!r} holds more than the {_size(max_bytes)} mjlearn reads of one: "
            f"expected {expected}"
        )
    return data


def read_json_input(
    path: str | os.PathLike[str], kind: str, error: type[Exception], max_bytes: int = JSON_MAX_BYTES
) -> object:
    """The JSON value in the input file at `path` (see `read_input`). Raises `error` for a file that is
    not UTF-8 JSON, nests deeper than the parser can follow or holds an integer too long to convert."""
    data = read_input(path, kind, "a JSON file", error, max_bytes)
    try:
        return json.loads(data.decode("utf-8"))
    except RecursionError:
        raise error(f"{kind} {str(path)!r} nests too deeply to read: expected a JSON file") from None
    except UnicodeDecodeError:
        raise error(f"{kind} {str(path)!r} is not UTF-8 text: expected a JSON file") from None
    except ValueError as problem:  # JSONDecodeError, and the integer-length limit
        raise error(f"{kind} {str(path)!r} is not valid JSON ({problem})") from None


def _size(n: int) -> str:
    return f"{n / MiB:g} MiB" if n >= MiB else f"{n} bytes"


@contextlib.contextmanager
def protected_inputs(paths: Iterable[str | os.PathLike[str]]) -> Iterator[None]:
    """While the block runs, no output is written over any of these input files (`check_output_file`
    refuses them, and so every writer): not under its own name, another spelling of it, nor a hard link.
    Names that are not regular files (a robot's name, a folder, nothing yet) are left out."""
    previous = dict(_PROTECTED)
    for path in paths:
        try:
            info = os.stat(path)
        except (OSError, ValueError):
            continue
        if stat.S_ISREG(info.st_mode):
            _PROTECTED.setdefault((info.st_dev, info.st_ino), str(path))
    try:
        yield
    finally:
        _PROTECTED.clear()
        _PROTECTED.update(previous)


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """Raise unless `path` may receive an output file: nothing there, or a regular file that is not one of
    the command's inputs (`protected_inputs`); a writable folder.

    Raises OutputPathError (a device, FIFO, socket, symlink or folder under that name, or an input file)
    or EnvironmentIOError (a read-only or forbidden folder).
    """
    path = Path(path)
    try:
        info = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):  # nothing there (a file in its way: see below)
        info = None
    except OSError as error:
        raise io_error("write", path, error) from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise OutputPathError(
            f"output {str(path)!r} is {_kind(info.st_mode)}: mjlearn writes only over regular files "
            "(or where nothing exists); choose another path"
        )
    if info is not None and (info.st_dev, info.st_ino) in _PROTECTED:
        raise OutputPathError(
            f"output {str(path)!r} is the same file as the input "
            f"{_PROTECTED[info.st_dev, info.st_ino]!r}: writing it would replace that input; choose "
            "another path"
        )
    _check_writable_ancestor(path)
    return path


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Raise unless `path` is a folder (or a symlink to one) or can be made one, in a writable place.

    Raises OutputPathError (something else under that name) or EnvironmentIOError (not writable).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        mode = os.lstat(path).st_mode
        kind = "a file" if stat.S_ISREG(mode) else _kind(mode)
        raise OutputPathError(f"output folder {str(path)!r} is {kind}, not a folder; choose another path")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            reason = "read-only file system" if _read_only(path) else "permission denied"
            raise EnvironmentIOError(f"cannot write into {str(path)!r} ({reason})")
    else:
        _check_writable_ancestor(path)
    return path


def make_dir(path: str | os.PathLike[str]) -> Path:
    """Create an output folder (and its parents), checked by `check_output_dir`."""
    path = check_output_dir(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise io_error("create folder", path, error) from None
    return path


def remove_output(path: str | os.PathLike[str]) -> None:
    """Remove an earlier output (a folder's completion marker, say) before new work replaces it."""
    path = check_output_file(path)
    try:
        path.unlink(missing_ok=True)
    except OSError as error:
        raise io_error("remove", path, error) from None


def remove_outputs(folder: str | os.PathLike[str], names) -> None:
    """Remove an earlier run's `names` from `folder` before new work writes them, so that the folder
    never mixes two runs' files."""
    for name in names:
        remove_output(Path(folder) / name)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_temporaries(folder: str | os.PathLike[str]) -> list[str]:
    """Remove the temporaries of writers that are gone: made on this host by a process that no longer
    exists, or older than STALE_AFTER_S; return their names. A live writer's temporary is kept."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        if not is_partial(entry.name):
            continue
        match = _TAG.search(entry.name)
        try:
            if match and match["host"] == _HOST and int(match["pid"]) != os.getpid():
                stale = not _alive(int(match["pid"]))
            else:
                stale = now - entry.stat(follow_symlinks=False).st_mtime > STALE_AFTER_S
            if stale and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(entry.name)
        except OSError:
            continue  # another cleaner got there first, or it is not ours to remove
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside `path`, keeping its suffix; renamed onto `path` when the block succeeds.

    On any error (or KeyboardInterrupt) the temporary file is removed and `path` is untouched; an
    OSError becomes EnvironmentIOError naming `path`. Raises OutputPathError when `path` is not a
    regular file (see check_output_file).
    """
    path = check_output_file(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_temporaries(path.parent)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.{_HOST}-{os.getpid()}.",
            suffix=PARTIAL_SUFFIX + path.suffix,
            dir=path.parent,
        )
        os.close(fd)
    except OSError as error:
        raise io_error("write", path, error) from None
    try:
        yield Path(tmp)
        check_output_file(path)  # nothing else appeared under the name while we wrote
        os.chmod(tmp, FILE_MODE)  # mkstemp makes 0600; a finished file gets the usual permissions
        os.replace(tmp, path)
    except BaseException as error:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(error, OSError):
            raise io_error("write", path, error) from error
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside `path`; on success fsync it and rename it onto `path`."""
    with atomic_path(path) as tmp, open(tmp, mode) as handle:
        yield handle
        handle.flush()
        os.fsync(handle.fileno())


def to_jsonable(value):
    """numpy scalars and arrays, and paths, as JSON types (json's `default` hook)."""
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def strict_json(obj) -> tuple[object, list[str]]:
    """`obj` in plain JSON types with every NaN/inf replaced by None, and the keys where that happened
    (as `a.b[2].c`)."""
    found: list[str] = []

    def clean(value, where: str):
        if isinstance(value, dict):
            return {k: clean(v, f"{where}.{k}" if where else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, (str, int, bool)) or value is None:
            return value
        if isinstance(value, float):
            if math.isfinite(value):
                return value
            found.append(where or "(value)")
            return None
        return clean(to_jsonable(value), where)

    return clean(obj, ""), found


def dumps(obj, indent: int | None = None) -> str:
    """`obj` as strict JSON text: numpy values and paths converted, NaN/inf written as null; a dict
    gains `nonfinite_as_null` listing those keys."""
    clean, found = strict_json(obj)
    if found and isinstance(clean, dict):
        clean[NONFINITE_KEY] = found
    return json.dumps(clean, indent=indent, allow_nan=False)


def write_json(path: str | os.PathLike[str], obj) -> None:
    """Write `obj` as indented strict JSON, atomically."""
    with atomic_write(path, "w") as handle:
        handle.write(dumps(obj, indent=2))
        handle.write("\n")


def read_tagged_torch_file(
    path: Path, error: type[Exception], what: str, file_format: str, version: int
) -> tuple[dict, dict]:
    """(metadata, tensors) of a torch file mjlearn wrote with a JSON `metadata` tagged `file_format` and
    `version` (a model.pt, a policy.pt), every tensor float32 or float64 and finite, and the robot it
    names a robot's name, never a path. Raises `error` for a file that does not load (or holds pickled
    objects other than tensors), is not of that format, is of another version, or fails those checks."""
    meta, tensors = _load_tagged(path, error, what)
    if not isinstance(meta, dict) or meta.get("format") != file_format:
        raise error(f"{path.name} is not an mjlearn {what} file")
    if meta.get("version") != version:
        raise error(
            f"{path.name} has {what} format version {meta.get('version')!r}; this mjlearn reads {version}"
        )
    robot = meta.get("robot")
    if isinstance(robot, str) and not _ROBOT_NAME.fullmatch(robot):
        raise error(
            f"{path.name}: {what} metadata 'robot' must be a robot's name (what it was made for, checked "
            f"against the robot it is used with), got {robot[:80]!r}"
        )
    _check_tensors(path, tensors, error)
    return meta, tensors


# a robot's name: its MJCF file's stem, never a path (a file names the robot it was made for, and the
# loaders check it against the robot they are given or load by name; they load no MJCF it names)
_ROBOT_NAME = re.compile(r"(?!\.{1,2}$)[^/\\\x00]{1,255}(?<!\.xml)")
_PICKLED_GLOBAL = re.compile(r"GLOBAL (\S+)")
STORED_DTYPES = ("float32", "float64")  # what a model's or a policy's parameters are stored as


def _load_tagged(path: Path, error: type[Exception], what: str) -> tuple[object, dict]:
    """(metadata, tensors) as a weights-only torch.load gives them. Raises `error`."""
    import pickle

    import torch  # here, not at the top: this module is imported before anything heavy

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        return json.loads(payload["metadata"]), dict(payload["tensors"])
    except pickle.UnpicklingError as problem:  # weights_only met something it will not build
        found = _PICKLED_GLOBAL.search(str(problem))
        raise error(
            f"{path.name} holds pickled Python objects"
            + (f" ({found[1].rstrip('.,')})" if found else "")
            + f", code that mjlearn will not run: it is not an mjlearn {what}, which stores only tensors"
        ) from None
    except Exception as problem:  # torch raises many kinds for truncated or foreign files
        raise error(
            f"{path.name} is not a readable mjlearn {what} (truncated, corrupt or foreign: "
            f"{type(problem).__name__}: {' '.join(str(problem).split())[:200]})"
        ) from None


def _check_tensors(path: Path, tensors: dict, error: type[Exception]) -> None:
    """Every stored value a finite float32/float64 tensor under a string name. Raises `error`."""
    import torch

    for key, value in tensors.items():
        if not isinstance(key, str) or not isinstance(value, torch.Tensor):
            raise error(f"{path.name}: stored parameter {str(key)[:80]!r} is not a named tensor")
        if str(value.dtype).removeprefix("torch.") not in STORED_DTYPES:
            raise error(
                f"{path.name}: stored parameter {key[:80]!r} is {str(value.dtype).removeprefix('torch.')}: "
                f"mjlearn stores parameters as {' or '.join(STORED_DTYPES)} only"
            )
        if not bool(torch.isfinite(value).all()):
            raise error(f"{path.name}: stored parameter {key[:80]!r} holds NaN or inf values")


MAX_VARIABLES = 256  # observation columns a stored model or policy may name; more is not a sensor set
SIZE_SLACK_BYTES = 1 << 20  # what a stored model may allocate beyond its tensors (index buffers, masks)


def check_metadata(path: Path, meta: dict, kinds: dict[str, type], error: type[Exception], what: str) -> None:
    """Every key of `kinds` in a tagged torch file's metadata, of its type, and its 'variables' (where
    `kinds` has them) 1..MAX_VARIABLES distinct names. Raises `error`."""
    for key, kind in kinds.items():
        if key not in meta:
            raise error(f"{path.name}: {what} metadata lacks {key!r}")
        if not isinstance(meta[key], kind) or isinstance(meta[key], bool):
            raise error(
                f"{path.name}: {what} metadata {key!r} has the wrong type (expected {kind.__name__}): "
                f"got {str(meta[key])[:80]!r}"
            )
    if "variables" not in kinds:
        return
    names = meta["variables"]
    if not names or len(names) > MAX_VARIABLES or len(set(map(str, names))) != len(names):
        raise error(f"{path.name}: {what} metadata 'variables' must be 1..{MAX_VARIABLES} distinct names")
    if not all(isinstance(n, str) for n in names):
        raise error(f"{path.name}: {what} metadata 'variables' must be names, got {str(names)[:80]!r}")


def check_described_size(path: Path, error: type[Exception], what: str, build, tensors: dict) -> None:
    """Refuse metadata describing something (`what`: "'mlp' model") far larger than the tensors the file
    stores: `build()` makes it on torch's meta device, which allocates nothing, and its tensors are
    counted. Something that cannot be built there is left to its loader's own shape checks. Raises
    `error`, and whatever `build` raises for metadata that describes nothing valid."""
    import torch

    stored = sum(t.numel() * t.element_size() for t in tensors.values())
    try:
        with torch.device("meta"):
            probe = build()
    except (RuntimeError, NotImplementedError):
        return
    parts = probe if isinstance(probe, torch.nn.Module) else vars(probe)
    planned = sum(t.numel() * t.element_size() for t in _tensors_in(parts))
    if planned > 2 * stored + SIZE_SLACK_BYTES:
        raise error(
            f"{path.name}: its metadata describes a {what} of {planned / 2**20:.4g} MiB, "
            f"but the file stores {stored / 2**20:.4g} MiB of parameters: corrupt or hostile"
        )


def _tensors_in(value, seen: set[int] | None = None):
    """Every tensor reachable from `value` (modules' parameters and buffers, containers), once each."""
    import torch

    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, torch.Tensor):
        yield value
    elif isinstance(value, torch.nn.Module):
        yield from (
            t for t in [*value.parameters(), *value.buffers()] if id(t) not in seen and not seen.add(id(t))
        )
    elif isinstance(value, dict):
        for item in value.values():
            yield from _tensors_in(item, seen)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _tensors_in(item, seen)
