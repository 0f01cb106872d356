"""Training logs: one row per epoch (epoch, train loss, validation loss, learning rate, seconds).

Every network model keeps the rows of its last fit (`NeuralModel.train_log`) and writes them as
`train_log.csv` beside its `model.pt`. While a fit runs, `observe_training(*observers)` hands each row
to observers as it is made: `TensorBoardLog(dir)` writes the same scalars for TensorBoard (the
optional `tensorboard` extra: `pip install "mjlearn[tensorboard]"`).
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import io
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import astuple, dataclass, fields
from pathlib import Path

from mjlearn.core.fileio import atomic_write, check_output_dir
from mjlearn.errors import ConfigError, OutputPathError

TRAIN_LOG = "train_log.csv"  # the file name beside model.pt


@dataclass(frozen=True)
class EpochRecord:
    """One epoch of a network's training."""

    epoch: int  # 1-based
    train_loss: float  # mean minibatch loss over the epoch (the model's own loss: MSE or Gaussian NLL)
    val_loss: float  # validation MSE of the normalised change after the epoch (nan without validation data)
    lr: float  # the optimiser's learning rate during the epoch
    seconds: float  # wall seconds since the fit started, at the end of the epoch


EpochObserver = Callable[[EpochRecord], None]
_OBSERVERS: contextvars.ContextVar[tuple[EpochObserver, ...]] = contextvars.ContextVar(
    "mjlearn_training_observers", default=()
)


@contextlib.contextmanager
def observe_training(*observers: EpochObserver | None) -> Iterator[None]:
    """Within the block, every network fit calls each observer with each epoch's record (None: skipped)."""
    token = _OBSERVERS.set(_OBSERVERS.get() + tuple(o for o in observers if o is not None))
    try:
        yield
    finally:
        _OBSERVERS.reset(token)


def notify(record: EpochRecord) -> None:
    """Hand one epoch's record to the observers of the enclosing `observe_training` blocks."""
    for observer in _OBSERVERS.get():
        observer(record)


def write_train_log(path: str | os.PathLike[str], rows: Sequence[EpochRecord]) -> Path:
    """Write the rows as CSV (header: the EpochRecord fields), atomically."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow([f.name for f in fields(EpochRecord)])
    for row in rows:
        writer.writerow(["" if isinstance(v, float) and math.isnan(v) else repr(v) for v in astuple(row)])
    path = Path(path)
    with atomic_write(path, "w") as handle:
        handle.write(text.getvalue())
    return path


def read_train_log(path: str | os.PathLike[str]) -> list[EpochRecord]:
    """The rows of a train_log.csv (empty validation losses read as nan)."""
    with open(path, newline="") as handle:
        return [
            EpochRecord(
                epoch=int(row["epoch"]),
                train_loss=float(row["train_loss"]),
                val_loss=float(row["val_loss"] or "nan"),
                lr=float(row["lr"]),
                seconds=float(row["seconds"]),
            )
            for row in csv.DictReader(handle)
        ]


def require_tensorboard(log_dir: str | os.PathLike[str] | None = None) -> None:
    """Check before work that TensorBoard logging can run: raise ConfigError naming the extra to
    install when tensorboard is missing, OutputPathError / EnvironmentIOError when `log_dir` is not a
    folder that can be made (`fileio.check_output_dir`)."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        raise ConfigError(
            '--tensorboard needs the tensorboard package: pip install "mjlearn[tensorboard]" '
            "(or pip install tensorboard)"
        ) from None
    if log_dir is not None:
        try:
            check_output_dir(log_dir)
        except OutputPathError as error:
            raise OutputPathError(f"--tensorboard: {error}") from None


@contextlib.contextmanager
def tensorboard_logging(log_dir: str | os.PathLike[str] | None) -> Iterator[None]:
    """Within the block, network fits log their epochs for TensorBoard in `log_dir` (None: no logging)."""
    if log_dir is None:
        yield
        return
    board = TensorBoardLog(log_dir)
    try:
        with observe_training(board):
            yield
    finally:
        board.close()


class TensorBoardLog:
    """An epoch observer writing loss/train, loss/validation, lr and seconds as TensorBoard scalars.

    `prefix` names the run's tag group (e.g. "round1/" for the stack's refits). Raises ConfigError
    naming the extra to install when tensorboard is missing.
    """

    def __init__(self, log_dir: str | os.PathLike[str], prefix: str = ""):
        require_tensorboard()
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(log_dir))
        self.prefix = prefix

    def __call__(self, record: EpochRecord) -> None:
        scalars = {"loss/train": record.train_loss, "lr": record.lr, "seconds": record.seconds}
        if not math.isnan(record.val_loss):
            scalars["loss/validation"] = record.val_loss
        for tag, value in scalars.items():
            self.writer.add_scalar(self.prefix + tag, value, record.epoch)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
