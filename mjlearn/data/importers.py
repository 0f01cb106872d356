"""Real flight logs into mjlearn datasets, by format: `import_log(path, format, options)`.

Add a format by adding a module with an `import_<format>(path, options) -> (Dataset, ImportReport)`
function and registering it in FORMATS.
"""

from __future__ import annotations

import os
from collections.abc import Callable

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
    return FORMATS[format](path, options)
