"""Record: a mission's :class:`Result` and the run directory it is saved as (the output
contract). The directory's files, columns and arrays are declared once in :mod:`.schema`;
:mod:`.writer` writes them, :func:`load_run` (:mod:`.reader`) reads them back into an equal
``Result`` (:func:`results_equal`).
"""

from . import schema
from .reader import load_run
from .result import Result, result_differences, results_equal
from .schema import HYPERPARAMETER_COLUMNS, METRIC_COLUMNS, metric_columns
from .writer import npz_bytes, write_files

__all__ = [
    "Result",
    "METRIC_COLUMNS",
    "HYPERPARAMETER_COLUMNS",
    "metric_columns",
    "load_run",
    "npz_bytes",
    "result_differences",
    "results_equal",
    "schema",
    "write_files",
]
