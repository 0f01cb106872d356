"""A grid of independent cells run on a process pool or a Ray cluster, resumable.

A cell is a pure function of its config that writes its own folder; `metrics.json` is written last
(atomically), so its presence marks the cell complete. Before a cell runs, the grid removes its old
metrics.json and records in `cell.json` a hash of the config it runs (`config_hash`); `resume=True`
reuses a finished cell only when that hash matches, and reruns it otherwise (`resume_plan` says which).
Every cell runs with a fixed number of torch threads, so results do not depend on the backend or the
worker count.

Process control of the local pool: workers ignore SIGINT (the parent decides) and exit on their own
when the parent is gone (SIGKILL, SIGTERM, a crash), so none is left running; on Ctrl-C or any error
the parent cancels every queued cell at once and kills the workers, keeping the finished cells.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import hashlib
import json
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from tqdm import tqdm

from mjlearn.core.fileio import make_dir, read_json_input, remove_output, strict_json, write_json
from mjlearn.errors import ConfigError, EnvironmentIOError, MjlearnError

Backend = Literal["local", "ray"]  # a process pool on this machine, or Ray
BACKENDS: tuple[str, ...] = get_args(Backend)
METRICS_FILE = "metrics.json"
CELL_FILE = "cell.json"  # {"config_hash": ..., "config": ...}: what the cell in this folder ran with
PARENT_POLL_S = 0.5  # how often a worker checks that its parent is still there


@dataclass(frozen=True)
class Cell:
    """One unit of work: a name (its folder under the grid's output) and the config it runs."""

    name: str  # folder name, unique within the grid
    config: object  # a frozen config dataclass, passed to the cell function as is


@dataclass(frozen=True)
class GridOptions:
    """How to run a grid."""

    backend: Backend = "local"  # "local" (process pool) or "ray"
    workers: int | None = None  # local worker processes (default: all cores); Ray CPUs for a local Ray
    resume: bool = False  # skip cells whose metrics.json already exists
    address: str | None = None  # Ray cluster address ("auto" or host:port); None starts a local Ray
    threads_per_cell: int = 1  # torch threads inside each cell (fixed, for identical results)
    gpus_per_cell: float = 0.0  # Ray GPU resources per cell
    progress: bool = True  # show a progress bar over cells
    # "auto": a caller's batches of cells run together (a study's lockstep flights); "off": each alone
    lockstep: str = "auto"

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"unknown backend {self.backend!r}: expected one of {', '.join(BACKENDS)}")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")
        if self.threads_per_cell < 1:
            raise ConfigError(f"threads per cell must be >= 1, got {self.threads_per_cell}")
        if not self.gpus_per_cell >= 0:
            raise ConfigError(f"--gpus-per-cell must be >= 0, got {self.gpus_per_cell}")
        if self.lockstep not in ("auto", "off"):
            raise ConfigError(f"--lockstep must be auto or off, got {self.lockstep!r}")


def config_fingerprint(config) -> object:
    """What identifies a cell's work: `config.fingerprint()` where the config defines it (RunConfig
    adds its robot's MJCF digest), else its dataclass fields, else the config itself (a dict, say)."""
    if hasattr(config, "fingerprint"):
        return config.fingerprint()
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return dataclasses.asdict(config)
    return config


def config_hash(config) -> str:
    """sha256 of the config's fingerprint as canonical JSON (sorted keys)."""
    clean, _ = strict_json(config_fingerprint(config))
    return hashlib.sha256(json.dumps(clean, sort_keys=True).encode()).hexdigest()


def _run_cell(
    fn: Callable[[object, Path], dict], cell: Cell, folder: Path, threads: int, digest: str
) -> dict:
    """Run one cell in this process with a fixed thread count; errors become a failed cell, not a crash.

    The folder first loses its old metrics.json and records the config hash, so that a cell killed
    in flight is never taken for finished, nor a finished one for another config's.
    """
    import torch

    torch.set_num_threads(threads)
    try:
        _start_cell(cell, folder, digest)
        return fn(cell.config, folder)
    except MjlearnError as error:
        return {"error": f"{type(error).__name__}: {error}"}


def _run_task(fns: tuple, task: Sequence[Cell], out_dir: Path, threads: int) -> list[tuple[str, dict]]:
    """One task of the grid: a cell alone, or a batch of cells through the batch function; (name,
    metrics) of each. A batch that raises fails each of its cells with the error."""
    fn, batch_fn = fns
    if len(task) == 1 or batch_fn is None:
        return [(c.name, _run_cell(fn, c, out_dir / c.name, threads, config_hash(c.config))) for c in task]
    import torch

    torch.set_num_threads(threads)
    folders = [out_dir / c.name for c in task]
    try:
        for cell, folder in zip(task, folders):
            _start_cell(cell, folder, config_hash(cell.config))
        results = batch_fn([c.config for c in task], folders)
    except MjlearnError as error:
        results = [{"error": f"{type(error).__name__}: {error}"}] * len(task)
    return [(c.name, result) for c, result in zip(task, results)]


def _start_cell(cell: Cell, folder: Path, digest: str) -> None:
    """The cell's folder without its old metrics.json and with the config hash it runs (see _run_cell)."""
    make_dir(folder)
    remove_output(folder / METRICS_FILE)
    write_json(folder / CELL_FILE, {"config_hash": digest, "config": config_fingerprint(cell.config)})


class _UnreadableRecord(Exception):
    """A cell's record that exists but cannot be read: its cell is rerun, as an unfinished one."""


def _read_record(path: Path) -> dict | None:
    """A cell's JSON object at `path`, or None where there is none; raise _UnreadableRecord for anything
    else there (not UTF-8, not JSON, nested too deeply, too large, not an object, not a regular file)."""
    if not os.path.lexists(path):
        return None
    record = read_json_input(path, "cell record", _UnreadableRecord)
    if not isinstance(record, dict):
        raise _UnreadableRecord(f"cell record {str(path)!r} holds {type(record).__name__}, not a JSON object")
    return record


def _finished(folder: Path, digest: str | None) -> tuple[dict | None, str | None]:
    """(the metrics of a completed cell folder that ran the config hashed `digest`, when given, or None;
    why its records could not be read, or None)."""
    try:
        metrics = _read_record(folder / METRICS_FILE)
        if metrics is None or digest is None:
            return metrics, None
        record = _read_record(folder / CELL_FILE)
        return (metrics if record is not None and record.get("config_hash") == digest else None), None
    except _UnreadableRecord as error:
        return None, str(error)


def completed(folder: Path, digest: str | None = None) -> dict | None:
    """The metrics of a completed cell folder (that ran the config hashed `digest`, when given), or None:
    also where its records cannot be read, so that the cell runs again."""
    return _finished(folder, digest)[0]


@dataclass(frozen=True)
class ResumePlan:
    """What `--resume` does with each cell of a grid."""

    reused: tuple[str, ...]  # finished with the same config: kept
    rerun: tuple[str, ...]  # finished, but with another config (or an unrecorded one): run again
    missing: tuple[str, ...]  # never finished (or its records unreadable): run
    unreadable: tuple[str, ...] = ()  # why a cell's records could not be read, one per such cell

    def line(self) -> str:
        line = (
            f"resume: {len(self.reused)} cells reused, {len(self.rerun)} rerun (their config changed), "
            f"{len(self.missing)} not finished before"
        )
        if self.unreadable:
            more = f" (and {len(self.unreadable) - 1} more)" if len(self.unreadable) > 1 else ""
            line += f"; {len(self.unreadable)} with unreadable records, rerun: {self.unreadable[0]}{more}"
        return line


def resume_plan(cells: Sequence[Cell], out_dir: Path) -> ResumePlan:
    """Sort a grid's cells by what `resume=True` will do with them in `out_dir`."""
    reused, rerun, missing, unreadable = [], [], [], []
    for cell in cells:
        folder = Path(out_dir) / cell.name
        metrics, problem = _finished(folder, config_hash(cell.config))
        if problem is not None:
            unreadable.append(problem)
        if metrics is not None:
            reused.append(cell.name)
        elif problem is None and completed(folder) is not None:
            rerun.append(cell.name)
        else:  # never finished, or not readably
            missing.append(cell.name)
    return ResumePlan(tuple(reused), tuple(rerun), tuple(missing), tuple(unreadable))


Batcher = Callable[[Sequence[Cell], int], list[list[Cell]]]  # (cells to run, workers) -> batches
BatchFn = Callable[[Sequence[object], Sequence[Path]], list[dict]]  # (configs, folders) -> metrics


def run_grid(
    cells: Sequence[Cell],
    fn: Callable[[object, Path], dict],
    out_dir: Path,
    options: GridOptions = GridOptions(),
    batches: tuple[Batcher, BatchFn] | None = None,
) -> dict[str, dict]:
    """Run `fn(cell.config, out_dir / cell.name)` for every cell; return metrics by cell name.

    `batches` (with `options.lockstep` "auto"): (batcher, batch_fn): the cells still to run are split by
    `batcher(cells, workers)`, and a batch of several runs as one task, `batch_fn(configs, folders)`
    returning each cell's metrics (a study's lockstep flights: mjlearn.experiments.lockstep)."""
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ConfigError("grid cells must have unique names")
    out_dir = make_dir(out_dir)
    results: dict[str, dict] = {}
    todo = []
    for cell in cells:
        done = completed(out_dir / cell.name, config_hash(cell.config)) if options.resume else None
        if done is not None:
            results[cell.name] = done
        else:
            todo.append(cell)
    bar = tqdm(
        total=len(cells), initial=len(results), desc="cells", disable=not options.progress, unit="cell"
    )
    workers = options.workers or os.cpu_count() or 1
    tasks = [[cell] for cell in todo]
    batch_fn = None
    if batches is not None and options.lockstep == "auto":
        batcher, batch_fn = batches
        tasks = batcher(todo, workers)
    runner = _run_ray if options.backend == "ray" else _run_local
    for name, metrics in runner(tasks, (fn, batch_fn), out_dir, options):
        results[name] = metrics
        bar.update(1)
    bar.close()
    return {name: results[name] for name in names}


def _run_local(tasks, fns, out_dir: Path, options: GridOptions):
    workers = options.workers or os.cpu_count() or 1
    threads = options.threads_per_cell
    if workers == 1 or len(tasks) <= 1:
        for task in tasks:
            yield from _run_task(fns, task, out_dir, threads)
        return
    context = multiprocessing.get_context("spawn")  # no forked torch/OpenMP/GL state
    before = set(multiprocessing.active_children())
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_worker_init, initargs=(os.getpid(),)
    )
    futures: list[concurrent.futures.Future] = []
    try:
        with _sigint_ignored():  # workers start with SIGINT ignored (inherited), before any import
            futures = [pool.submit(_run_task, fns, task, out_dir, threads) for task in tasks]
        for future in concurrent.futures.as_completed(futures):
            yield from future.result()
    except BaseException as error:  # Ctrl-C, an error, or the consumer stopped: nothing more starts
        for future in futures:
            future.cancel()
        started = set(multiprocessing.active_children()) - before
        for process in started:
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        for process in started:
            process.join(timeout=10)
        if isinstance(error, concurrent.futures.process.BrokenProcessPool):
            raise EnvironmentIOError(
                "a grid worker process died (killed, or out of memory); finished cells are kept: "
                "rerun with --resume, with fewer --workers if memory is short"
            ) from error
        raise
    pool.shutdown(wait=True)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored in the main thread while workers are spawned (they inherit it across exec)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _worker_init(parent: int) -> None:
    """In each local worker: SIGINT is the parent's to handle, and the worker exits when it is gone.

    tqdm's lock is a thread lock here: its default multiprocessing lock is a named semaphore, which a
    worker killed on Ctrl-C could not release (the resource tracker would then warn about it).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.set_lock(threading.RLock())
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True, name="parent-watch").start()


def _exit_with_parent(parent: int) -> None:
    """Poll the parent's pid; once this worker has been handed to another (the parent died), exit."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _run_ray(tasks, fns, out_dir: Path, options: GridOptions):
    try:
        import ray
    except ImportError:
        raise MjlearnError(
            "--backend ray needs Ray: pip install 'mjlearn[ray]' (or pip install ray)"
        ) from None
    started = False
    if not ray.is_initialized():
        if options.address:
            ray.init(address=options.address, log_to_driver=False)
        else:
            ray.init(  # a local instance on loopback only
                num_cpus=options.workers or os.cpu_count(),
                log_to_driver=False,
                include_dashboard=False,
                _node_ip_address="127.0.0.1",
            )
        started = True
    pending = []
    try:
        remote = ray.remote(num_cpus=options.threads_per_cell, num_gpus=options.gpus_per_cell)(_run_task)
        pending = [remote.remote(fns, task, out_dir, options.threads_per_cell) for task in tasks]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield from ray.get(ready[0])
    except BaseException:  # Ctrl-C or an error: stop every cell not finished, on a cluster too
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
