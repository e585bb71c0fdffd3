"""Parquet trip records, read a record batch at a time in memory that does not grow with them."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from savmarl.errors import ScenarioError
from savmarl.scenario.trips.batch import BATCH, Batch, Position
from savmarl.scenario.trips.files import TripFile


def parquet_batches(trip_file: TripFile, at: Position) -> Iterator[Batch]:
    """The records of a checked Parquet file, `BATCH` at a time, with only the columns the
    import uses; ``at`` is told the bytes read so far (in proportion to the rows)."""
    source = str(trip_file.path)
    names = list(dict.fromkeys(trip_file.columns.values()))
    row = 0
    try:
        # a row group at a time, its pages read as needed: pyarrow's default pre-buffers
        # the column chunks of every row group, so memory would grow with the file
        parquet = pq.ParquetFile(trip_file.path, pre_buffer=False, buffer_size=8 << 20)
        batches = (
            record_batch
            for group in range(parquet.num_row_groups)
            for record_batch in parquet.iter_batches(
                batch_size=BATCH, columns=names, row_groups=[group]
            )
        )
        for record_batch in batches:
            columns = {}
            for name in names:
                column = record_batch.column(name)
                if pa.types.is_dictionary(column.type):  # categorical: its values
                    column = column.dictionary_decode()
                if pa.types.is_timestamp(column.type):
                    # as the row-by-row reader did: to microseconds, as Python's datetime
                    column = column.cast(pa.timestamp("us", column.type.tz), safe=False)
                columns[name] = column
            n = record_batch.num_rows
            lines = np.arange(row + 1, row + n + 1, dtype=np.int64)
            row += n
            data = {role: columns[name] for role, name in trip_file.columns.items()}
            if trip_file.rows:
                at(trip_file.size * row // trip_file.rows)
            yield Batch(lines, None, None, data)
    except (OSError, pa.ArrowException) as error:
        raise ScenarioError(
            "file", str(error), "a readable Parquet file", source=source, row=row
        ) from None
    at(trip_file.size)
