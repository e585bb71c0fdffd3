"""Trip records read in batches and added up with numpy, in memory that does not grow with them.

`expand_trip_paths` expands ``--trips`` (files, folders, globs) and `check_trip_files` checks
every file before a record is read; `TripReader` reads the files batch by batch (pyarrow's CSV
parser on blocks of the raw text, pyarrow's Parquet reader by record batch) and adds each batch
to a `Tally` with vectorised numpy.

Every record is checked exactly as the row-by-row reader that came before: the values the fast
paths recognise (``2018-01-01 08:10:00``, digit-only zone ids, plain decimals, Parquet
timestamps and numbers) are converted with numpy, and every other value goes through the same
Python functions as before (`parse_time`, `parse_int`, `parse_float`), one by one. A CSV block
with a quote character, a lone carriage return or a NUL byte, where pyarrow's parser and
Python's ``csv`` module could disagree, is read from there on with the ``csv`` module.

The modules, by role:

- `schema`: the two schemas' column names by role, `resolve_columns`, the reasons a record is
  set aside;
- `values`: the scalar parsers (`parse_int`, `parse_float`, `parse_time`, `present`);
- `files`: `TripFile`, `expand_trip_paths`, `check_trip_files` (form, header, column types);
- `csv_reader` and `parquet_reader`: a file's records as `Batch`es;
- `decoders`: a batch's columns of times, zone ids and numbers, vectorised;
- `reader`: `TripReader`, the record checks and the sums;
- `tally`: `Tally`, the sums themselves.
"""

from savmarl.scenario.trips.files import TripFile, check_trip_files, expand_trip_paths
from savmarl.scenario.trips.reader import TripReader
from savmarl.scenario.trips.schema import (
    GENERIC_COLUMNS,
    KM_PER_MILE,
    REASONS,
    REQUIRED_ROLES,
    SCHEMAS,
    TLC_COLUMNS,
    resolve_columns,
)
from savmarl.scenario.trips.tally import Tally
from savmarl.scenario.trips.values import parse_float, parse_int, parse_time, present

__all__ = [
    "GENERIC_COLUMNS",
    "KM_PER_MILE",
    "REASONS",
    "REQUIRED_ROLES",
    "SCHEMAS",
    "TLC_COLUMNS",
    "Tally",
    "TripFile",
    "TripReader",
    "check_trip_files",
    "expand_trip_paths",
    "parse_float",
    "parse_int",
    "parse_time",
    "present",
    "resolve_columns",
]
