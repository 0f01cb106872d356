"""Real flight logs into mjlearn datasets, by format: `import_log(path, format, options)`.

Add a format by adding a module with an `import_<format>(path, options) -> (Dataset, ImportReport)`
function and registering it in FORMATS. An importer never stores a value that is not finite: it drops
(or, with `--on-bad-row error`, refuses) the rows holding one, in the log's units or in mjlearn's, and
`Dataset.save` refuses any that slipped through.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from mjlearn.data.dataset import Dataset
from mjlearn.data.lambert_sas import FORMAT as LAMBERT_SAS
from mjlearn.data.lambert_sas import import_lambert_sas
from mjlearn.data.log_import import ImportOptions, ImportReport
from mjlearn.errors import UnknownNameError

Importer = Callable[[str | os.PathLike[str], ImportOptions], tuple[Dataset, ImportReport]]
FORMATS: dict[str, Importer] = {LAMBERT_SAS: import_lambert_sas}


def import_log(
    path: str | os.PathLike[str], format: str, options: ImportOptions = ImportOptions()
) -> tuple[Dataset, ImportReport]:
    """The log at `path` as a Dataset, and what the import found.

    Raises UnknownNameError for an unknown format, LogFileError for a file that is not of it (or
    holds bad rows), ConfigError for options the log cannot honour.
    """
    if format not in FORMATS:
        raise UnknownNameError("log format", format, FORMATS)
    # Huge logged values may overflow in an importer's checks of the log (a chain break, a _0dx that
    # disagrees), never in what it stores (above): no warnings for those.
    with np.errstate(over="ignore", invalid="ignore"):
        return FORMATS[format](path, options)
