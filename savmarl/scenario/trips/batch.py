"""`Batch`: the records of one file that the readers hand over to be checked and added up."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

BATCH = 65_536
"""Records per batch: of Parquet, and of CSV read with the csv module."""
Position = Callable[[int], None]
"""Told the bytes of its file read so far, as a reader goes (for the progress bar)."""


@dataclass
class Batch:
    """Records of one file, in order: their lines, which are malformed, and the others' values."""

    lines: np.ndarray
    """Line (CSV) or row (Parquet) of each record."""
    malformed: np.ndarray | None
    """Records with the wrong number of fields (CSV), or None."""
    fields: np.ndarray | None
    """Fields of each malformed record."""
    data: dict[str, pa.Array]
    """Role -> values of the records that are not malformed."""
