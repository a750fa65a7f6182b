"""Shared test helpers."""

from app.csv_import import CANONICAL_HEADER as _HEADER
from app.csv_import import TRANSIENT_HEADER as _TRANSIENT_HEADER
from app.csv_import import dataset_csv

CANONICAL_HEADER = _HEADER + "\n"
"""The canonical header line, ready to prepend rows to."""
TRANSIENT_HEADER = _TRANSIENT_HEADER + "\n"
"""The canonical header line of a transient file (recorded runs), ready to prepend rows to."""

__all__ = ["CANONICAL_HEADER", "TRANSIENT_HEADER", "dataset_csv"]
