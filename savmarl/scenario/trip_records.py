"""Trip records read in batches and added up with numpy, in memory that does not grow with them.

`find_trip_files` expands ``--trips`` (files, folders, globs) and checks every file before a
record is read; `TripReader` reads the files batch by batch (pyarrow's CSV parser on blocks of
the raw text, pyarrow's Parquet reader by record batch) and adds each batch to a `Tally` with
vectorised numpy.

Every record is checked exactly as the row-by-row reader that came before: the values the fast
paths recognise (``2018-01-01 08:10:00``, digit-only zone ids, plain decimals, Parquet
timestamps and numbers) are converted with numpy, and every other value goes through the same
Python functions as before (`parse_time`, `parse_int`, `parse_float`), one by one. A CSV block
with a quote character, a lone carriage return or a NUL byte, where pyarrow's parser and
Python's ``csv`` module could disagree, is read from there on with the ``csv`` module.
"""

from __future__ import annotations

import codecs
import csv
import datetime as dt
import glob
import gzip
import io
import math
import os
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from savmarl.errors import ScenarioError
from savmarl.scenario.model import HOURS_PER_DAY, HOURS_PER_WEEK

SCHEMAS = ("tlc", "generic")
KM_PER_MILE = 1.609344
BATCH = 65_536
"""Parquet records per batch."""
CSV_BLOCK = 4 << 20
"""Bytes of CSV text parsed at a time (about 70,000 TLC records)."""

# Why a record is set aside, in the order the checks run: a record is counted once, under the
# first reason that applies.
REASONS = (
    "malformed_row",  # a CSV row with the wrong number of fields
    "duplicate_id",  # its trip_id was seen before (only where the records have a trip_id)
    "unparsable_time",  # a departure (or TLC drop-off) time that is not a date and time
    "unknown_zone",  # an origin or destination that is not an integer id of the zone table
    "negative_duration",  # drop-off before pick-up, or a negative duration_min
    "zero_duration",  # drop-off at the pick-up time: no travel time can be learnt from it
    "bad_duration",  # a duration_min that is not a finite number
    "bad_distance",  # a distance that is not a finite number >= 0
)

# Column names by role; the first present wins. TLC names are matched case-insensitively,
# since the published files spell them inconsistently (PULocationID, PUlocationID).
TLC_COLUMNS = {
    "departure": ("tpep_pickup_datetime", "lpep_pickup_datetime", "pickup_datetime"),
    "arrival": ("tpep_dropoff_datetime", "lpep_dropoff_datetime", "dropoff_datetime"),
    "origin": ("PULocationID",),
    "destination": ("DOLocationID",),
    "distance_mi": ("trip_distance", "trip_miles"),
    "id": ("trip_id",),
}
GENERIC_COLUMNS = {
    "departure": ("departure_time",),
    "origin": ("origin_zone",),
    "destination": ("destination_zone",),
    "duration_min": ("duration_min",),
    "distance_km": ("distance_km",),
    "id": ("trip_id",),
}
REQUIRED_ROLES = {"tlc": ("departure", "arrival", "origin", "destination"),
                  "generic": ("departure", "origin", "destination")}  # fmt: skip
TRIP_SUFFIXES = (".csv", ".csv.gz", ".parquet", ".pq", ".gz")

EPOCH = dt.datetime(1970, 1, 1)
EPOCH_DATE = EPOCH.date()
US_PER_DAY = 86_400_000_000
US_PER_HOUR = 3_600_000_000
ONE_US = dt.timedelta(microseconds=1)


# ====================================================================================== values
def parse_int(value: Any) -> int | None:
    """An integer id from a CSV string or a Parquet value; None if it is not one."""
    if type(value) is str:  # the common case first: int() takes "12" and " 12 "
        try:
            return int(value)
        except ValueError:
            pass
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return int(value) if math.isfinite(value) and value == int(value) else None
    try:
        text = str(value).strip()
        number = float(text)
    except ValueError:
        return None
    return int(number) if math.isfinite(number) and number == int(number) else None


def parse_float(value: Any) -> float | None:
    """A number from a CSV string or a Parquet value; None if it is not one."""
    if type(value) is str:
        try:
            return float(value)
        except ValueError:
            return None
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    try:
        return float(str(value).strip())
    except ValueError:
        return None


_TIME_FORMATS = ("%m/%d/%Y %I:%M:%S %p", "%m/%d/%Y %H:%M:%S", "%m/%d/%Y %H:%M")


def parse_time(value: Any) -> dt.datetime | None:
    """A clock time: ISO 8601 (``2018-01-01 00:21:05``) or NYC Open Data's
    ``01/01/2018 12:21:05 AM``. An offset, if given, is kept, not converted."""
    if isinstance(value, dt.datetime):
        return value
    if not isinstance(value, str):
        return None
    text = value.strip()
    if len(text) <= 10:  # a date without a time of day has no hour
        return None
    try:
        return dt.datetime.fromisoformat(text)
    except ValueError:
        pass
    for fmt in _TIME_FORMATS:
        try:
            return dt.datetime.strptime(text, fmt)
        except ValueError:
            continue
    return None


def present(value: Any) -> bool:
    """A value is given: not null, not blank."""
    return value is not None and not (isinstance(value, str) and not value.strip())


# ====================================================================================== tally
@dataclass
class Tally:
    """The running sums of an import: what the scenario is computed from."""

    n: int
    counts: np.ndarray = field(init=False)
    """Used trips by (hour of week, origin, destination)."""
    duration_sum: np.ndarray = field(init=False)
    duration_n: np.ndarray = field(init=False)
    distance_sum: np.ndarray = field(init=False)
    distance_n: np.ndarray = field(init=False)
    days: set[int] = field(default_factory=set)
    """Days (since 1970-01-01) on which a used trip departs."""
    records: int = 0
    used: int = 0
    zero_distance: int = 0
    bad: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    examples: dict[str, list[str]] = field(default_factory=lambda: {r: [] for r in REASONS})

    def __post_init__(self) -> None:
        n = self.n
        self.counts = np.zeros((HOURS_PER_WEEK, n, n))
        self.duration_sum = np.zeros((HOURS_PER_DAY, n, n))
        self.duration_n = np.zeros((HOURS_PER_DAY, n, n))
        self.distance_sum = np.zeros((n, n))
        self.distance_n = np.zeros((n, n))

    def days_per_weekday(self) -> np.ndarray:
        """Days of each weekday (Mon first) present."""
        days = np.fromiter(self.days, dtype=np.int64, count=len(self.days))
        return np.bincount((days + 3) % 7, minlength=7)  # 1970-01-01 was a Thursday

    def day_range(self) -> tuple[str | None, str | None]:
        """The first and last day present, ISO dates."""
        if not self.days:
            return None, None
        first, last = (EPOCH_DATE + dt.timedelta(days=d) for d in (min(self.days), max(self.days)))
        return first.isoformat(), last.isoformat()


# ====================================================================================== files
@dataclass(frozen=True)
class TripFile:
    """One trip-record file, checked: its form, its header and the columns of each role."""

    path: Path
    kind: str
    """``"csv"``, ``"csv.gz"`` or ``"parquet"``."""
    header: tuple[str, ...]
    columns: dict[str, str]
    """Role -> the file's column name."""
    size: int
    rows: int | None
    """Records, where the file says (Parquet)."""


def expand_trip_paths(trips: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The files named by ``trips``: files, folders (their files, sorted) and glob patterns.

    A folder gives every file in it that is not hidden, so that nothing in it is skipped
    silently; a file that is not trip records is then an error naming it.
    """
    paths: list[Path] = []
    for item in trips:
        text = os.fspath(item)
        path = Path(text)
        if path.is_dir():
            inside = sorted(p for p in path.iterdir() if not p.name.startswith("."))
            for sub in inside:
                if sub.is_dir():  # not read, and not to be skipped silently
                    raise ScenarioError(
                        "trips", str(sub), f"only files in {text}: give the folder inside "
                        f"too, or a pattern such as '{text}/**/*.parquet'", source=text,
                    )  # fmt: skip
            files = [p for p in inside if p.is_file()]
            if not files:
                raise ScenarioError(
                    "trips", text, "a folder holding trip-record files", source=text
                )
            paths += files
        elif path.exists() or not any(char in text for char in "*?["):
            paths.append(path)
        else:
            matches = sorted(Path(p) for p in glob.glob(text, recursive=True))
            files = [p for p in matches if p.is_file()]
            if not files:
                raise ScenarioError(
                    "trips", text, "a pattern matching at least one trip-record file",
                    source=text,
                )  # fmt: skip
            paths += files
    if not paths:
        raise ScenarioError("trips", "no files", "at least one trip-record file")
    return paths


def _kind(path: Path) -> str:
    """The file's form, from its first bytes (and its name where they say nothing)."""
    source = str(path)
    if not path.is_file():
        raise ScenarioError("file", source, "a trip-record file", source=source)
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 16)
    except OSError as error:
        raise ScenarioError("file", str(error), "a readable file", source=source) from None
    suffix = path.suffix.lower()
    if head[:4] == b"PAR1":
        return "parquet"
    if suffix in (".parquet", ".pq"):
        raise ScenarioError(
            "file", "no Parquet magic bytes", "a Parquet file (its name ends in .parquet)",
            source=source,
        )  # fmt: skip
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as f:
                head, kind = f.read(1 << 16), "csv.gz"
        except (OSError, EOFError, zlib.error) as error:
            raise ScenarioError("file", str(error), "a readable gzip file", source=source) from None
    elif suffix == ".gz":
        raise ScenarioError("file", "no gzip magic bytes", "a gzip file", source=source)
    else:
        kind = "csv"
    # text, or binary data of some other form (a zip, a spreadsheet, an image)
    expected = "trip records as CSV (UTF-8 text), CSV.gz or Parquet"
    if b"\0" in head:
        raise ScenarioError(
            "file", "binary data that is neither CSV nor Parquet", expected, source=source
        )
    try:
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
    except UnicodeDecodeError as error:
        raise ScenarioError(
            "file", f"bytes that are not UTF-8 at offset {error.start} (binary data, or text "
            "in another encoding)", expected, source=source,
        ) from None  # fmt: skip
    return kind


def resolve_columns(
    header: Sequence[str], schema: str, source: str, first: TripFile | None = None
) -> dict[str, str]:
    """Role -> the file's column name, for the roles present; a required one missing fails."""
    table = TLC_COLUMNS if schema == "tlc" else GENERIC_COLUMNS
    lower = {name.lower(): name for name in header}
    found = {}
    for role, names in table.items():
        for name in names:
            if name.lower() in lower:
                found[role] = lower[name.lower()]
                break
    for role in REQUIRED_ROLES[schema]:
        if role not in found:
            other = (
                f"; the first file, {first.path.name}, has {first.columns[role]}"
                if first is not None
                else ""
            )
            raise ScenarioError(
                table[role][0],
                "a missing column",
                f"a column {' or '.join(table[role])} in the {schema} schema (see "
                f"docs/importing.md; --schema picks the other one){other}",
                source=source,
            )
    return found


_KINDS = {
    "departure": ("timestamp or text", lambda t: pa.types.is_timestamp(t) or _is_text(t)),
    "arrival": ("timestamp or text", lambda t: pa.types.is_timestamp(t) or _is_text(t)),
    "origin": ("integer, number or text", lambda t: _is_number(t) or _is_text(t)),
    "destination": ("integer, number or text", lambda t: _is_number(t) or _is_text(t)),
    "distance_mi": ("number or text", lambda t: _is_number(t) or _is_text(t)),
    "distance_km": ("number or text", lambda t: _is_number(t) or _is_text(t)),
    "duration_min": ("number or text", lambda t: _is_number(t) or _is_text(t)),
}


_is_string_view = getattr(pa.types, "is_string_view", lambda t: False)  # pyarrow >= 16


def _is_text(t: pa.DataType) -> bool:
    return pa.types.is_string(t) or pa.types.is_large_string(t) or _is_string_view(t)


def _is_number(t: pa.DataType) -> bool:
    return pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_decimal(t)


def check_trip_files(paths: Sequence[Path], schema: str) -> list[TripFile]:
    """Every file's form, header and column types, before a record is read.

    Raises one `ScenarioError` naming the first file that is not trip records: not CSV or
    Parquet, unreadable, a required column missing, or a column of a type that cannot hold
    its role (a Parquet zone id stored as a date, say) or that differs from the first file's.
    """
    checked: list[TripFile] = []
    types: dict[str, tuple[pa.DataType, Path]] = {}
    for path in paths:
        source = str(path)
        kind = _kind(path)
        rows = None
        if kind == "parquet":
            try:
                parquet = pq.ParquetFile(path)
                schema_arrow = parquet.schema_arrow
                rows = parquet.metadata.num_rows
            except (OSError, pa.ArrowException) as error:
                raise ScenarioError(
                    "file", str(error), "a readable Parquet file", source=source
                ) from None
            header = tuple(schema_arrow.names)
        else:
            header = tuple(_read_csv_header(path, kind))
        first = checked[0] if checked else None
        columns = resolve_columns(header, schema, source, first)
        if kind == "parquet":
            for role, name in columns.items():
                if role not in _KINDS:
                    continue
                column_type = schema_arrow.field(name).type
                if pa.types.is_dictionary(column_type):  # categorical: read as its values
                    column_type = column_type.value_type
                what, usable = _KINDS[role]
                if not usable(column_type) and not pa.types.is_null(column_type):
                    seen = types.get(role)
                    also = f" (as in {seen[1].name}: {seen[0]})" if seen else ""
                    raise ScenarioError(
                        name, f"a {column_type} column", f"a {what} column{also}", source=source
                    )
                types.setdefault(role, (column_type, path))
        checked.append(TripFile(path, kind, header, columns, path.stat().st_size, rows))
    return checked


def _read_csv_header(path: Path, kind: str) -> list[str]:
    """The header row, read as the ``csv`` module reads it (a BOM is dropped)."""
    with _open_csv(path, kind) as (_, raw):
        text = io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")
        try:
            header = next(csv.reader(text), None)
        except (csv.Error, UnicodeDecodeError, EOFError, OSError, zlib.error) as error:
            raise ScenarioError("file", str(error), "readable CSV", source=str(path)) from None
    if header is None:
        raise ScenarioError("header", "an empty file", "a header row", source=str(path))
    return [h.strip() for h in header]


class _open_csv:
    """The raw file (for its position) and the stream of its bytes (decompressed)."""

    def __init__(self, path: Path, kind: str) -> None:
        self.path, self.kind = path, kind

    def __enter__(self) -> tuple[BinaryIO, BinaryIO]:
        try:
            self.file = open(self.path, "rb")
        except OSError as error:
            raise ScenarioError(
                "file", str(error), "a readable file", source=str(self.path)
            ) from None
        stream = gzip.GzipFile(fileobj=self.file) if self.kind == "csv.gz" else self.file
        return self.file, stream  # type: ignore[return-value]

    def __exit__(self, *exc: object) -> None:
        self.file.close()


# ====================================================================================== batches
@dataclass
class _Batch:
    """Records of one file, in order: their lines, which are malformed, and the others' values."""

    lines: np.ndarray
    """Line (CSV) or row (Parquet) of each record."""
    malformed: np.ndarray | None
    """Records with the wrong number of fields (CSV), or None."""
    fields: np.ndarray | None
    """Fields of each malformed record."""
    data: dict[str, pa.Array]
    """Role -> values of the records that are not malformed."""


class _Chain(io.RawIOBase):
    """Bytes already read, then the rest of a stream."""

    def __init__(self, head: bytes, rest: BinaryIO) -> None:
        self.head, self.rest = memoryview(head), rest

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        if len(self.head):
            n = min(len(buffer), len(self.head))
            buffer[:n] = self.head[:n]
            self.head = self.head[n:]
            return n
        data = self.rest.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)


class TripReader:
    """Reads checked trip files batch by batch into a `Tally`.

    ``progress``, if given, is called after every batch with (records so far, bytes read so
    far, bytes in all files).
    """

    def __init__(
        self,
        zone_ids: Sequence[int],
        schema: str,
        strict: bool,
        progress: Callable[[int, int, int], None] | None = None,
    ) -> None:
        self.schema = schema
        self.strict = strict
        self.progress = progress
        self.tally = Tally(len(zone_ids))
        ids = np.asarray(zone_ids, dtype=np.int64)
        self.order = np.argsort(ids, kind="stable")
        self.sorted_ids = ids[self.order]
        # zone ids are usually small: a table from id to zone, else a sorted search
        self.lookup = None
        if len(ids) and ids.min() >= 0 and ids.max() < 1 << 22:
            self.lookup = np.full(int(ids.max()) + 1, -1, dtype=np.int64)
            self.lookup[ids] = np.arange(len(ids))
        self.seen_ids: set[str] = set()
        self.done_bytes = 0
        self.total_bytes = 0

    # ------------------------------------------------------------------ files
    def read(self, files: Sequence[TripFile]) -> Tally:
        """Add every record of ``files`` to the tally, in order."""
        self.total_bytes = sum(f.size for f in files)
        for trip_file in files:
            batches = (
                self._parquet_batches(trip_file)
                if trip_file.kind == "parquet"
                else self._csv_batches(trip_file)
            )
            for batch in batches:
                self._add(batch, trip_file)
                if self.progress is not None:
                    self.progress(self.tally.records, self.done_bytes, self.total_bytes)
        # pyarrow keeps freed batches for reuse; the scenario is built next and needs the room
        pa.default_memory_pool().release_unused()
        return self.tally

    def _parquet_batches(self, trip_file: TripFile) -> Iterator[_Batch]:
        source = str(trip_file.path)
        names = list(dict.fromkeys(trip_file.columns.values()))
        row = 0
        start = self.done_bytes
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
                    self.done_bytes = start + trip_file.size * row // trip_file.rows
                yield _Batch(lines, None, None, data)
        except (OSError, pa.ArrowException) as error:
            raise ScenarioError(
                "file", str(error), "a readable Parquet file", source=source, row=row
            ) from None
        self.done_bytes = start + trip_file.size

    def _csv_batches(self, trip_file: TripFile) -> Iterator[_Batch]:
        """Blocks of whole lines parsed by pyarrow, their line numbers counted with numpy."""
        path, header = trip_file.path, list(trip_file.header)
        source = str(path)
        # the last column of a repeated name wins, as in a dict built from the row
        where = {name: i for i, name in enumerate(header)}
        wanted = {role: where[name] for role, name in trip_file.columns.items()}
        start = self.done_bytes
        with _open_csv(path, trip_file.kind) as (file, stream):
            try:
                data = stream.read(CSV_BLOCK)
                bom = 3 if data.startswith(codecs.BOM_UTF8) else 0
                end = data.find(b"\n")
                while end < 0:  # a header longer than a block
                    more = stream.read(CSV_BLOCK)
                    if not more:
                        end = len(data)
                        break
                    data += more
                    end = data.find(b"\n")
                first = data[bom : end + 1]
                if b'"' in first or b"\r" in first.rstrip(b"\r\n") or b"\0" in first:
                    # a header the csv module must split: all of the file goes the slow way
                    whole = _Chain(data, stream)
                    yield from self._python_batches(whole, source, wanted, 0, None)
                    return
                carry, line = data[end + 1 :], 1  # the line last read
                while True:
                    more = stream.read(CSV_BLOCK)
                    data = carry + more
                    if not data:
                        break
                    cut = len(data) if not more else data.rfind(b"\n") + 1
                    if cut == 0:  # a line longer than a block
                        carry = data
                        continue
                    block, carry = data[:cut], data[cut:]
                    batch = None
                    if not _needs_python(block):
                        batch = self._arrow_block(block, source, header, wanted, line)
                    if batch is None:  # from here on the csv module reads the file
                        rest = _Chain(block + carry, stream)
                        width = len(header)
                        yield from self._python_batches(rest, source, wanted, line, width)
                        return
                    line += batch[1]
                    self.done_bytes = start + file.tell()
                    if len(batch[0].lines):
                        yield batch[0]
                    if not more:
                        break
            except (OSError, EOFError, zlib.error) as error:
                raise ScenarioError("file", str(error), "readable CSV", source=source) from None
        self.done_bytes = start + trip_file.size

    def _arrow_block(
        self, block: bytes, source: str, header: list[str], wanted: dict[str, int], line: int
    ) -> tuple[_Batch, int] | None:
        """A block of whole lines with no quote, lone CR or NUL: pyarrow splits the fields.

        Returns the batch and the lines it spans, or None if pyarrow and the line count
        disagree (then the csv module reads it).
        """
        if not block.isascii():
            try:
                block.decode("utf-8")
            except UnicodeDecodeError as error:
                bad_line = line + 1 + block.count(b"\n", 0, error.start)
                raise ScenarioError(
                    "file", str(error), "readable CSV (UTF-8 text)", source=source, row=bad_line
                ) from None
        skipped = [0]

        def skip(_: Any) -> str:
            skipped[0] += 1
            return "skip"

        names = [f"c{i}" for i in range(len(header))]
        include = sorted(set(wanted.values()))
        try:
            table = pa_csv.read_csv(
                pa.BufferReader(block),
                read_options=pa_csv.ReadOptions(
                    column_names=names, use_threads=False, block_size=max(len(block) + 1, 1 << 20)
                ),
                parse_options=pa_csv.ParseOptions(invalid_row_handler=skip),
                convert_options=pa_csv.ConvertOptions(
                    column_types={names[i]: pa.string() for i in include},
                    include_columns=[names[i] for i in include],
                    strings_can_be_null=False,
                    quoted_strings_can_be_null=False,
                ),
            )
        except pa.ArrowInvalid:
            return None
        blank = block.startswith((b"\n", b"\r\n")) or b"\n\n" in block or b"\n\r\n" in block
        malformed = fields = None
        if not blank and not skipped[0]:  # the usual case: a record on every line
            n_lines = table.num_rows
            record_lines = np.arange(line + 1, line + 1 + n_lines, dtype=np.int64)
        else:  # count lines with numpy: blank ones hold no record, malformed ones are set aside
            b = np.frombuffer(block, dtype=np.uint8)
            ends = np.flatnonzero(b == 10)
            if not len(ends) or ends[-1] != len(b) - 1:  # the file's last line, unterminated
                ends = np.append(ends, len(b))
            starts = np.empty_like(ends)
            starts[0] = 0
            starts[1:] = ends[:-1] + 1
            content_end = ends.copy()
            has_cr = content_end > starts
            has_cr[has_cr] = b[content_end[has_cr] - 1] == 13
            content_end -= has_cr
            nonempty = content_end > starts
            record_lines = (line + 1 + np.flatnonzero(nonempty)).astype(np.int64)
            n_lines = len(ends)
            if skipped[0]:
                commas = np.flatnonzero(b == 44)
                per_line = np.bincount(np.searchsorted(ends, commas), minlength=len(ends)) + 1
                fields = per_line[nonempty]
                malformed = fields != len(header)
                if int(malformed.sum()) != skipped[0]:
                    return None
        if table.num_rows + skipped[0] != len(record_lines):
            return None
        data = {role: table.column(f"c{i}").combine_chunks() for role, i in wanted.items()}
        return _Batch(record_lines, malformed, fields, data), n_lines

    def _python_batches(
        self, raw: io.RawIOBase, source: str, wanted: dict[str, int], line: int, width: int | None
    ) -> Iterator[_Batch]:
        """Records read by the csv module; from the header on where ``width`` (the header's
        fields) is None.

        A quoted field may span lines, as CSV allows, but not past the end of the file nor over
        more than `MAX_RECORD_LINES` lines: a quote left open is a malformed record at its first
        line (``fields`` -1), and reading goes on from the next line. A lenient reader would
        swallow every line after a stray quote into one field.
        """
        encoding = "utf-8-sig" if width is None else "utf-8"
        text = io.TextIOWrapper(io.BufferedReader(raw, 1 << 20), encoding=encoding, newline="")
        number = 0
        try:
            if width is None:
                number = 1
                width = len(next(csv.reader([next(text, "")])))
            start = number
            lines: list[int] = []
            malformed: list[bool] = []
            fields: list[int] = []
            values: dict[str, list[str]] = {role: [] for role in wanted}
            for number, row in _csv_records(text, start):  # noqa: B020 - the error names it
                if row is not None and not row:
                    continue
                lines.append(line + number)
                bad = row is None or len(row) != width
                malformed.append(bad)
                fields.append(-1 if row is None else len(row))
                if not bad:
                    for role, i in wanted.items():
                        values[role].append(row[i])
                if len(lines) >= BATCH:
                    yield _python_batch(lines, malformed, fields, values)
                    lines, malformed, fields = [], [], []
                    values = {role: [] for role in wanted}
            if lines:
                yield _python_batch(lines, malformed, fields, values)
        except (csv.Error, UnicodeDecodeError, EOFError, OSError, zlib.error) as error:
            raise ScenarioError(
                "file", str(error), "readable CSV", source=source, row=line + number
            ) from None

    # ------------------------------------------------------------------ records
    def _add(self, batch: _Batch, trip_file: TripFile) -> None:
        """Check every record of the batch and add the used ones to the tally."""
        tally, columns, schema = self.tally, trip_file.columns, self.schema
        data = batch.data
        m = len(next(iter(data.values())))
        checks: list[tuple[str, str, np.ndarray]] = []  # (reason, role, fails), in order
        if "id" in columns:
            checks.append(("duplicate_id", "id", self._duplicates(data["id"])))
        departure = _times(data["departure"])
        checks.append(("unparsable_time", "departure", ~departure.ok))
        arrival = None
        if schema == "tlc":
            arrival = _times(data["arrival"])
            checks.append(("unparsable_time", "arrival", ~arrival.ok))
        zones = []
        for role in ("origin", "destination"):
            values, ok = _ints(data[role])
            zone, known = self._zone(values)
            ok &= known
            zones.append(zone)
            checks.append(("unknown_zone", role, ~ok))
        duration = np.full(m, np.nan)
        if arrival is not None:
            mixed = _durations(departure, arrival, duration)
            checks.append(("unparsable_time", "arrival", mixed))
            length_role = "arrival"
        elif "duration_min" in columns:
            value, given, ok = _floats(data["duration_min"])
            checks.append(("bad_duration", "duration_min", given & ~ok))
            duration = np.where(given, value, np.nan)
            length_role = "duration_min"
        else:
            length_role = ""
        with np.errstate(invalid="ignore"):
            checks.append(("negative_duration", length_role, duration < 0))
            checks.append(("zero_duration", length_role, duration == 0))
        distance = np.full(m, np.nan)
        for role, scale in (("distance_mi", KM_PER_MILE), ("distance_km", 1.0)):
            if role in columns:
                value, given, ok = _floats(data[role])
                checks.append(("bad_distance", role, given & ~(ok & (value >= 0))))
                distance = np.where(given, value * scale, distance)
        # the first check a record fails is its reason
        first = np.full(m, len(checks), dtype=np.int64)
        for k in range(len(checks) - 1, -1, -1):
            first[checks[k][2]] = k
        used = first == len(checks)
        n_records = len(batch.lines)
        if batch.malformed is not None:
            check_of = np.full(n_records, -1, dtype=np.int64)  # -1: malformed
            check_of[~batch.malformed] = first
            valid_position = np.cumsum(~batch.malformed) - 1
        else:
            check_of = first
            valid_position = None
        tally.records += n_records
        bad = check_of != len(checks)
        if bad.any():
            self._set_aside(batch, trip_file, check_of, bad, checks, valid_position, data)
        if not used.any():
            return
        self._sum(departure.wall[used], zones[0][used], zones[1][used], duration[used],
                  distance[used])  # fmt: skip

    def _set_aside(
        self,
        batch: _Batch,
        trip_file: TripFile,
        check_of: np.ndarray,
        bad: np.ndarray,
        checks: list[tuple[str, str, np.ndarray]],
        valid_position: np.ndarray | None,
        data: dict[str, pa.Array],
    ) -> None:
        tally, columns = self.tally, trip_file.columns
        reason_index = {reason: i for i, reason in enumerate(REASONS)}
        to_reason = np.array([reason_index[c[0]] for c in checks] + [-1, 0], dtype=np.int64)
        reasons = to_reason[check_of]  # check_of -1 (malformed) picks the last: malformed_row
        bad_positions = np.flatnonzero(bad)

        def example(position: int) -> tuple[str, str, Any]:
            k = int(check_of[position])
            if k < 0:
                fields = int(batch.fields[position])  # type: ignore[index]
                width = len(trip_file.header)
                if fields < 0:
                    return "malformed_row", "row", "a quote left open (a stray quote)"
                return "malformed_row", "row", f"{fields} fields for {width} columns"
            reason, role, _ = checks[k]
            i = position if valid_position is None else int(valid_position[position])
            return reason, columns[role], data[role][i].as_py()

        if self.strict:
            position = int(bad_positions[0])
            reason, column, value = example(position)
            raise ScenarioError(
                column, value, f"a usable record (set aside as {reason}; --strict)",
                source=str(trip_file.path), row=int(batch.lines[position]),
            )  # fmt: skip
        counts = np.bincount(reasons[bad_positions], minlength=len(REASONS))
        for i, reason in enumerate(REASONS):
            if not counts[i]:
                continue
            tally.bad[reason] += int(counts[i])
            missing = 3 - len(tally.examples[reason])
            if missing <= 0:
                continue
            for position in bad_positions[reasons[bad_positions] == i][:missing]:
                _, column, value = example(int(position))
                tally.examples[reason].append(
                    f"{trip_file.path.name} row {int(batch.lines[position])}: {column} = {value!r}"
                )

    def _zone(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The zone (index) of each id, and whether the id is the zone table's."""
        if self.lookup is not None:
            inside = (values >= 0) & (values < len(self.lookup))
            zone = self.lookup[np.where(inside, values, 0)]
            known = inside & (zone >= 0)
            return np.maximum(zone, 0), known
        position = np.searchsorted(self.sorted_ids, values)
        position = np.minimum(position, len(self.sorted_ids) - 1)
        return self.order[position], self.sorted_ids[position] == values

    def _duplicates(self, values: pa.Array) -> np.ndarray:
        """Records whose trip_id was seen before; every id is remembered, as before."""
        seen = self.seen_ids
        duplicate = np.zeros(len(values), dtype=bool)
        for i, trip_id in enumerate(values.to_pylist()):
            if trip_id is not None:
                key = str(trip_id).strip()
                if key != "":
                    if key in seen:
                        duplicate[i] = True
                    else:
                        seen.add(key)
        return duplicate

    def _sum(
        self,
        wall: np.ndarray,
        origin: np.ndarray,
        destination: np.ndarray,
        duration: np.ndarray,
        distance: np.ndarray,
    ) -> None:
        """Add used records to the tally.

        ``np.add.at`` adds in record order, so the float sums are the same, bit for bit, as
        those of the row-by-row reader.
        """
        tally, n = self.tally, self.tally.n
        day = np.floor_divide(wall, US_PER_DAY)
        hour = (wall - day * US_PER_DAY) // US_PER_HOUR
        hour_of_week = ((day + 3) % 7) * HOURS_PER_DAY + hour
        pair = origin * n + destination
        np.add.at(tally.counts.reshape(-1), hour_of_week * (n * n) + pair, 1.0)
        timed = ~np.isnan(duration)
        cell = (hour * (n * n) + pair)[timed]
        np.add.at(tally.duration_sum.reshape(-1), cell, duration[timed])
        np.add.at(tally.duration_n.reshape(-1), cell, 1.0)
        zero = distance == 0
        tally.zero_distance += int(zero.sum())
        known = ~np.isnan(distance) & ~zero
        np.add.at(tally.distance_sum.reshape(-1), pair[known], distance[known])
        np.add.at(tally.distance_n.reshape(-1), pair[known], 1.0)
        tally.used += len(wall)
        low, high = int(day.min()), int(day.max())
        if high - low < 1 << 20:
            present_days = np.flatnonzero(np.bincount(day - low)) + low
        else:
            present_days = np.unique(day)
        tally.days.update(present_days.tolist())


MAX_RECORD_LINES = 100
"""The most lines one record's quoted field may span before its opening quote is taken as stray."""


def _csv_records(text: Iterator[str], number: int) -> Iterator[tuple[int, list[str] | None]]:
    """(line, fields) per record after line ``number``; fields None for a malformed record.

    A record ends on the line where its quotes balance. Its line is its last one, as the csv
    module counts; a record whose quote stays open to the end of the file or past
    `MAX_RECORD_LINES` lines is malformed at its first line, and its other lines are read again.
    """
    pending: list[str] = []  # lines read again after a stray quote, next one last
    source = iter(text)
    while True:
        if pending:
            first = pending.pop()
        else:
            first = next(source, None)
            if first is None:
                return
        number += 1
        record, taken, open_quote = [first], [], first.count('"') % 2 == 1
        while open_quote and len(record) < MAX_RECORD_LINES:
            more = pending.pop() if pending else next(source, None)
            if more is None:
                break
            record.append(more)
            taken.append(more)
            open_quote = (sum(part.count('"') for part in record) % 2) == 1
        if open_quote:
            pending.extend(reversed(taken))
            yield number, None
            continue
        number += len(taken)
        try:
            rows = list(csv.reader(io.StringIO("".join(record), newline=""), strict=True))
        except csv.Error:
            yield number, None
            continue
        yield number, rows[0] if rows else []


def _python_batch(
    lines: list[int], malformed: list[bool], fields: list[int], values: dict[str, list[str]]
) -> _Batch:
    data = {role: pa.array(v, type=pa.string()) for role, v in values.items()}
    return _Batch(
        np.array(lines, dtype=np.int64),
        np.array(malformed, dtype=bool),
        np.array(fields, dtype=np.int64),
        data,
    )


def _needs_python(block: bytes) -> bool:
    """A block pyarrow's parser might split otherwise than the csv module."""
    if b'"' in block or b"\0" in block:
        return True
    if b"\r" not in block:
        return False
    return block.count(b"\r") != block.count(b"\r\n")


# ====================================================================================== columns
def _text(values: pa.Array) -> pa.Array:
    return values if pa.types.is_string(values.type) else values.cast(pa.string())


def _parts(values: pa.Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, lengths, bytes) of a string array's values."""
    _, offsets, data = values.buffers()[:3]
    n = len(values)
    offsets_np = np.frombuffer(offsets, dtype=np.int32, count=n + 1, offset=values.offset * 4)
    offsets_np = offsets_np.astype(np.int64)
    chars = np.frombuffer(data, dtype=np.uint8) if data is not None else np.zeros(0, np.uint8)
    return offsets_np[:-1], np.diff(offsets_np), chars


def _not_null(values: pa.Array) -> np.ndarray:
    """Which values are not null."""
    if not values.null_count:
        return np.ones(len(values), dtype=bool)
    return values.is_valid().to_numpy(zero_copy_only=False)


def _fixed(starts: np.ndarray, chars: np.ndarray, width: int) -> np.ndarray:
    """The first ``width`` bytes of each value, one row each (all are that long)."""
    n = len(starts)
    first = int(starts[0]) if n else 0
    if n and int(starts[-1]) - first == (n - 1) * width:  # back to back: a view, no copy
        if np.array_equal(np.diff(starts), np.full(n - 1, width)):
            return chars[first : first + n * width].reshape(n, width)
    return chars[starts[:, None] + np.arange(width)]


_MONTH_DAYS = np.array([0, 31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31], dtype=np.int64)


def _civil_days(year: np.ndarray, month: np.ndarray, day: np.ndarray) -> tuple[np.ndarray, ...]:
    """Days since 1970-01-01 of valid dates, and which are valid."""
    leap = (year % 4 == 0) & ((year % 100 != 0) | (year % 400 == 0))
    month_ok = (month >= 1) & (month <= 12)
    days_in = _MONTH_DAYS[np.where(month_ok, month, 0)] + (leap & (month == 2))
    ok = (year >= 1) & month_ok & (day >= 1) & (day <= days_in)
    y = year - (month <= 2)
    era = y // 400
    yoe = y - era * 400
    doy = (153 * (month + np.where(month > 2, -3, 9)) + 2) // 5 + day - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146097 + doe - 719468, ok


_LUT_YEARS = (1900, 2200)
_year = np.repeat(np.arange(*_LUT_YEARS), 13 * 32)
_month = np.tile(np.repeat(np.arange(13), 32), _LUT_YEARS[1] - _LUT_YEARS[0])
_DAYS_LUT, _DAYS_OK = _civil_days(_year, _month, np.tile(np.arange(32), len(_year) // 32))
del _year, _month
"""Days since 1970 by (year - 1900, month, day): dates of 1900-2199 looked up, not computed."""


@dataclass
class _Times:
    ok: np.ndarray
    wall: np.ndarray
    """Microseconds since 1970-01-01 of the local clock time (offsets kept, not converted)."""
    python: dict[int, dt.datetime]
    """The times Python parsed: they may carry an offset, so durations use them as they are."""


@dataclass(frozen=True)
class _Layout:
    """A fixed-width time form: where it writes each field, and its other characters."""

    width: int
    year: tuple[int, ...]
    month: tuple[int, ...]
    day: tuple[int, ...]
    hour: tuple[int, ...]
    minute: tuple[int, ...]
    second: tuple[int, ...]
    separators: tuple[tuple[int, str], ...]


_TEXT_TIMES = (
    _Layout(  # 2018-01-01 08:10:00 (or T for the space)
        19, (0, 1, 2, 3), (5, 6), (8, 9), (11, 12), (14, 15), (17, 18),
        ((4, "-"), (7, "-"), (13, ":"), (16, ":")),
    ),
    _Layout(  # 01/01/2018 08:10:00 AM
        22, (6, 7, 8, 9), (0, 1), (3, 4), (11, 12), (14, 15), (17, 18),
        ((2, "/"), (5, "/"), (10, " "), (13, ":"), (16, ":"), (19, " "), (21, "M")),
    ),
)  # fmt: skip


def _text_times(block: np.ndarray, form: _Layout) -> tuple[np.ndarray, np.ndarray]:
    """Microseconds since 1970 of a fixed-width form's times (one a row), and which are
    valid: as strictly as ``datetime.fromisoformat`` and ``strptime`` read them."""
    chars = np.ascontiguousarray(block.T)  # a row per character: contiguous, fast columns
    fine = np.ones(len(block), dtype=bool)
    for column, char in form.separators:
        fine &= chars[column] == ord(char)
    digit = chars - np.uint8(48)  # wraps around below '0': > 9 unless a digit
    if form.width == 19:
        fine &= (chars[10] == ord(" ")) | (chars[10] == ord("T"))
        digit[10] = 0
        pm = None
    else:
        am, pm = chars[20] == ord("A"), chars[20] == ord("P")
        fine &= am | pm
        digit[20:] = 0
    for column, _ in form.separators:
        digit[column] = 0
    fine &= ~np.logical_or.reduce(digit > 9, axis=0)
    d = digit.astype(np.int32)

    def number(columns: tuple[int, ...]) -> np.ndarray:
        value = d[columns[0]].copy()
        for column in columns[1:]:
            value *= 10
            value += d[column]
        return value

    year, month, day = number(form.year), number(form.month), number(form.day)
    hour = number(form.hour).astype(np.int64)
    minute_second = number(form.minute) * 60 + number(form.second)
    key = (year * 13 + month) * 32 + day
    fine &= (month <= 12) & (day <= 31)
    fine &= (digit[form.minute[0]] <= 5) & (digit[form.second[0]] <= 5)
    if pm is None:
        fine &= hour <= 23
    else:  # 12:05:00 AM is 00:05
        fine &= (hour >= 1) & (hour <= 12)
        hour = hour % 12 + 12 * pm
    index = key - _LUT_YEARS[0] * 13 * 32
    inside = (index >= 0) & (index < len(_DAYS_LUT))
    index = np.where(inside, index, 0)
    days, valid = _DAYS_LUT[index], _DAYS_OK[index] & inside
    if not inside.all():  # years the table does not hold
        out = ~inside
        days[out], valid[out] = _civil_days(
            year[out].astype(np.int64), month[out].astype(np.int64), day[out].astype(np.int64)
        )
    fine &= valid
    return (days * 86_400 + hour * 3600 + minute_second) * 1_000_000, fine


def _times(values: pa.Array) -> _Times:
    """Clock times: Parquet timestamps and the common text forms with numpy, the rest as
    `parse_time` reads them."""
    n = len(values)
    ok = np.zeros(n, dtype=bool)
    wall = np.zeros(n, dtype=np.int64)
    slow = np.ones(n, dtype=bool)
    if pa.types.is_timestamp(values.type) and values.type.tz is None:
        wall = values.cast(pa.int64()).fill_null(0).to_numpy(zero_copy_only=False)
        ok = _not_null(values)
        slow[:] = False
    elif _is_text(values.type):
        values = _text(values)
        starts, lengths, chars = _parts(values)
        valid = _not_null(values)
        for form in _TEXT_TIMES:
            rows = (lengths == form.width) & valid
            if not rows.any():
                continue
            every = bool(rows.all())  # the usual case: one form throughout
            rows = np.arange(n) if every else np.flatnonzero(rows)
            block = _fixed(starts if every else starts[rows], chars, form.width)
            micros, fine = _text_times(block, form)
            if every and fine.all():
                wall, ok, slow = micros, fine, ~fine
                break
            wall[rows[fine]] = micros[fine]
            ok[rows[fine]] = True
            slow[rows[fine]] = False
    python: dict[int, dt.datetime] = {}
    rows = np.flatnonzero(slow)
    if len(rows):
        for i, value in zip(rows.tolist(), values.take(rows).to_pylist(), strict=True):
            when = parse_time(value)
            if when is not None:
                python[i] = when
                ok[i] = True
                wall[i] = (when.replace(tzinfo=None) - EPOCH) // ONE_US
    return _Times(ok, wall, python)


def _durations(departure: _Times, arrival: _Times, out: np.ndarray) -> np.ndarray:
    """Minutes from departure to arrival into ``out``; returns the records where one time has
    an offset and the other not (Python cannot subtract them)."""
    both = departure.ok & arrival.ok
    # microseconds / 1e6 is exactly rounded, as timedelta.total_seconds() is
    out[both] = (arrival.wall[both] - departure.wall[both]) / 1e6 / 60.0
    mixed = np.zeros(len(out), dtype=bool)
    for i in set(departure.python) | set(arrival.python):
        if not both[i]:
            continue
        start = departure.python.get(i) or EPOCH + dt.timedelta(microseconds=int(departure.wall[i]))
        end = arrival.python.get(i) or EPOCH + dt.timedelta(microseconds=int(arrival.wall[i]))
        try:
            out[i] = (end - start).total_seconds() / 60.0
        except TypeError:  # one time with an offset, one without
            mixed[i] = True
            out[i] = np.nan
    return mixed


def _ints(values: pa.Array) -> tuple[np.ndarray, np.ndarray]:
    """Integer zone ids (as `parse_int` reads them) and which records have one."""
    n = len(values)
    out = np.zeros(n, dtype=np.int64)
    ok = np.zeros(n, dtype=bool)
    slow = np.ones(n, dtype=bool)
    kind = values.type
    if pa.types.is_integer(kind):
        try:
            out = values.cast(pa.int64()).fill_null(0).to_numpy(zero_copy_only=False)
            ok = _not_null(values)
            slow[:] = False
        except pa.ArrowInvalid:  # uint64 beyond int64
            pass
    elif pa.types.is_floating(kind):
        number = values.cast(pa.float64()).fill_null(np.nan).to_numpy(zero_copy_only=False)
        with np.errstate(invalid="ignore"):
            whole = np.isfinite(number) & (number == np.floor(number))
            whole &= np.abs(number) < 2.0**63
        out[whole] = number[whole].astype(np.int64)
        ok = whole  # other floats are not ids: parse_int says so too
        slow[:] = False
    elif _is_text(kind):
        values = _text(values)
        _, lengths, _ = _parts(values)
        # ASCII digits only, so that pyarrow's cast and int() agree; 18 of them fit in int64
        plain = pc.ascii_is_decimal(values).fill_null(False)
        plain_np = plain.to_numpy(zero_copy_only=False) & (lengths <= 18)
        if plain_np.all():
            out = values.cast(pa.int64()).to_numpy(zero_copy_only=False)
        elif plain_np.any():
            mask = pa.array(plain_np)
            out = pc.if_else(mask, values, "0").cast(pa.int64()).to_numpy(zero_copy_only=False)
        ok, slow = plain_np, ~plain_np
    rows = np.flatnonzero(slow)
    if len(rows):
        out, ok = np.array(out), np.array(ok)  # writable copies
        for i, value in zip(rows.tolist(), values.take(rows).to_pylist(), strict=True):
            number = parse_int(value)
            if number is not None and -(2**63) <= number < 2**63:
                out[i] = number
                ok[i] = True
    return out, ok


def _floats(values: pa.Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(numbers, given, finite): as `present` and `parse_float` read them."""
    n = len(values)
    kind = values.type
    if pa.types.is_integer(kind) or pa.types.is_floating(kind):
        number = values.cast(pa.float64(), safe=False).fill_null(np.nan)
        number = number.to_numpy(zero_copy_only=False)
        given = _not_null(values)
        return number, given, np.isfinite(number)
    number = np.full(n, np.nan)
    given = np.zeros(n, dtype=bool)
    slow = np.ones(n, dtype=bool)
    if _is_text(kind):
        values = _text(values)
        _, lengths, _ = _parts(values)
        slow = lengths > 0  # "" is not given
        slow &= _not_null(values)
        if slow.all():
            # every number pyarrow's parser takes, float() takes too, and reads the same (both
            # round correctly); a column with anything else goes the way below
            try:
                number = values.cast(pa.float64()).to_numpy(zero_copy_only=False)
                return number, slow, np.isfinite(number)
            except pa.ArrowInvalid:
                pass
        plain = pc.match_substring_regex(values, r"^[0-9]{1,15}(\.[0-9]{1,15})?$")
        plain = plain.to_numpy(zero_copy_only=False) & slow
        if plain.all():  # the usual case
            number = values.cast(pa.float64()).to_numpy(zero_copy_only=False)
            return number, plain, np.isfinite(number)
        rows = np.flatnonzero(plain)
        if len(rows):
            number[rows] = values.take(rows).cast(pa.float64()).to_numpy(zero_copy_only=False)
            given[rows] = True
            slow[rows] = False
    rows = np.flatnonzero(slow)
    if len(rows):
        for i, value in zip(rows.tolist(), values.take(rows).to_pylist(), strict=True):
            if present(value):
                given[i] = True
                parsed = parse_float(value)
                number[i] = np.nan if parsed is None else parsed
    with np.errstate(invalid="ignore"):
        return number, given, np.isfinite(number)
