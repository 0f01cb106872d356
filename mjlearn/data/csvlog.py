"""Numeric CSV logs read by column name: the table every log importer starts from.

Cells that are empty, NaN, infinite or not numbers are NaN in `values`; `bad_cells` says where, by
file line (and where a cell, finite in the log, is not once converted to mjlearn's units), so an
importer can skip such rows (and count them) or refuse the file naming the line. A log is read whole,
so it must be a regular file of at most LOG_MAX_BYTES.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjlearn.core.fileio import MiB, read_input
from mjlearn.errors import LogFileError

# The largest log read: the shared Crazyflie log is 3 MB; parsed, a CSV takes about 5x its size in memory.
LOG_MAX_BYTES = 256 * MiB


@dataclass(frozen=True, eq=False)
class CsvTable:
    """A CSV file's header and its rows as floats."""

    path: Path
    names: tuple[str, ...]  # the header, as written
    values: np.ndarray  # (rows, columns) float64, NaN where a cell is empty or not a number
    lines: np.ndarray  # (rows,) the file line of each row (the header is line 1)
    sha256: str  # of the file's bytes

    def has(self, name: str) -> bool:
        return name in self._index

    def column(self, name: str) -> np.ndarray:
        """The column called `name` (LogFileError naming it when the file lacks it)."""
        if name not in self._index:
            raise LogFileError(f"{self.path.name} lacks the required column {name!r}")
        return self.values[:, self._index[name]]

    @functools.cached_property
    def _index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    def bad_cells(self, names, scale: dict[str, float] | None = None) -> tuple[np.ndarray, dict[int, str]]:
        """Rows with a NaN cell in any of the columns `names`, or one that is not finite once multiplied
        by its column's `scale` (a unit conversion), and for each such row its first bad column."""
        columns = [self._index[n] for n in names]
        factors = np.array([(scale or {}).get(n, 1.0) for n in names])
        with np.errstate(over="ignore", invalid="ignore"):
            bad = ~np.isfinite(self.values[:, columns] * factors)
        rows = np.flatnonzero(bad.any(axis=1))
        return rows, {int(r): names[int(np.argmax(bad[r]))] for r in rows}


def read_csv(
    path: str | os.PathLike[str], what: str, check_header: Callable[[tuple[str, ...]], None] | None = None
) -> CsvTable:
    """Read a numeric CSV with a header row. Raises LogFileError for a file that is missing, not a regular
    file, over LOG_MAX_BYTES, not text, empty or ragged.

    `what` names the expected format in messages ("a lambert-sas log"); `check_header(names)` may
    refuse a file by its header before any row is read.
    """
    path = Path(path)
    raw = read_input(path, "log file", f"{what} (.csv)", LogFileError, LOG_MAX_BYTES)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise LogFileError(f"{path.name} is not a text CSV file: expected {what}") from None
    reader = csv.reader(text.splitlines())
    try:
        header = next(reader)
    except (StopIteration, csv.Error):
        raise LogFileError(f"{path.name} is empty: expected {what} with a header row") from None
    names = tuple(h.strip() for h in header)
    if check_header is not None:
        check_header(names)
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise LogFileError(f"{path.name}: the header repeats column(s) {repeated}")
    rows, lines = [], []
    try:
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue  # a blank line
            if len(row) != len(names):
                raise LogFileError(
                    f"{path.name} line {reader.line_num}: {len(row)} cells, the header has {len(names)}"
                )
            rows.append([_number(cell) for cell in row])
            lines.append(reader.line_num)
    except csv.Error as error:
        raise LogFileError(f"{path.name} line {reader.line_num}: not CSV ({error})") from None
    values = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    return CsvTable(path, names, values, np.array(lines, dtype=np.int64), hashlib.sha256(raw).hexdigest())


def _number(cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        return math.nan
    return value if math.isfinite(value) else math.nan
