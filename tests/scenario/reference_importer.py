"""The row-by-row trip-record reader that the streaming importer replaced, kept verbatim as the
reference the streaming reader must agree with (record by record, bit by bit).

`reference_import_trips` is `import_trips` with this reader in place of the streaming one.
"""

from __future__ import annotations

import csv
import datetime as dt
import gzip
import math
import os
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ScenarioError
from savmarl.scenario import importer
from savmarl.scenario.importer import (
    GENERIC_COLUMNS,
    KM_PER_MILE,
    REASONS,
    REQUIRED_ROLES,
    TLC_COLUMNS,
    ImportOptions,
    ImportReport,
    read_zone_table,
)
from savmarl.scenario.model import HOURS_PER_DAY, HOURS_PER_WEEK, Scenario
from savmarl.scenario.trips import Tally
from savmarl.scenario.trips.values import EPOCH_DATE

BATCH = 65_536


def reference_import_trips(
    trips: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    zones: str | os.PathLike[str],
    *,
    schema: str = "tlc",
    strict: bool = False,
    options: ImportOptions | None = None,
    options_source: str = "import options",
) -> tuple[Scenario, ImportReport]:
    """`import_trips` as it was: the records read one by one in Python."""
    options = options or ImportOptions()
    paths = [Path(trips)] if isinstance(trips, (str, os.PathLike)) else [Path(p) for p in trips]
    table = read_zone_table(zones)
    n = len(table.ids)
    index = {zone_id: i for i, zone_id in enumerate(table.ids)}
    old = _Tally(n)
    seen_ids: set = set()
    for path in paths:
        _read_records(path, schema, index, old, seen_ids, strict)
    tally = Tally(n)
    for name in ("counts", "duration_sum", "duration_n", "distance_sum", "distance_n"):
        setattr(tally, name, getattr(old, name))
    tally.days = {(day - EPOCH_DATE).days for days in old.days for day in days}
    tally.records, tally.used, tally.zero_distance = old.records, old.used, old.zero_distance
    tally.bad, tally.examples = old.bad, old.examples
    return importer.build_scenario(tally, table, options, options_source, str(paths[0]))


def _int(value: Any) -> int | None:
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


def _float(value: Any) -> float | None:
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


def _time(value: Any) -> dt.datetime | None:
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


@dataclass
class _Tally:
    """The running sums of an import."""

    n: int
    counts: np.ndarray = field(init=False)
    duration_sum: np.ndarray = field(init=False)
    duration_n: np.ndarray = field(init=False)
    distance_sum: np.ndarray = field(init=False)
    distance_n: np.ndarray = field(init=False)
    days: list[set[dt.date]] = field(default_factory=lambda: [set() for _ in range(7)])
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


class _Batch:
    """Used records waiting to be added to the tally with numpy."""

    def __init__(self) -> None:
        self.hour_of_week: list[int] = []
        self.origin: list[int] = []
        self.destination: list[int] = []
        self.duration: list[float] = []  # nan: none
        self.distance: list[float] = []  # nan: none

    def flush(self, tally: _Tally) -> None:
        if not self.origin:
            return
        how = np.array(self.hour_of_week)
        o, d = np.array(self.origin), np.array(self.destination)
        np.add.at(tally.counts, (how, o, d), 1.0)
        duration, distance = np.array(self.duration), np.array(self.distance)
        timed = ~np.isnan(duration)
        hod = how % HOURS_PER_DAY
        np.add.at(tally.duration_sum, (hod[timed], o[timed], d[timed]), duration[timed])
        np.add.at(tally.duration_n, (hod[timed], o[timed], d[timed]), 1.0)
        known = ~np.isnan(distance)
        np.add.at(tally.distance_sum, (o[known], d[known]), distance[known])
        np.add.at(tally.distance_n, (o[known], d[known]), 1.0)
        self.__init__()


def _columns(header: Sequence[str], schema: str, source: str) -> dict[str, str]:
    """Role -> the file's column name, for the roles present."""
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
            raise ScenarioError(
                table[role][0],
                "a missing column",
                f"a column {' or '.join(table[role])} in the {schema} schema (see "
                "docs/importing.md; --schema picks the other one)",
                source=source,
            )
    return found


@dataclass(frozen=True)
class _Malformed:
    """A CSV row with the wrong number of fields."""

    fields: int
    columns: int


def _csv_records(path: Path) -> Iterator[tuple[list[str], Iterator[tuple[int, Any]]]]:
    """The header, then (line, row) pairs; a row is a dict, or `_Malformed`."""
    source = str(path)
    try:
        handle = gzip.open(path, "rt", encoding="utf-8-sig", newline="") if path.suffix == ".gz" \
            else open(path, encoding="utf-8-sig", newline="")  # fmt: skip
    except OSError as error:
        raise ScenarioError("file", str(error), "a readable file", source=source) from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = next(reader, None)
            if header is None:
                raise ScenarioError("header", "an empty file", "a header row", source=source)
            header = [h.strip() for h in header]

            def rows() -> Iterator[tuple[int, Any]]:
                try:
                    for fields_ in reader:
                        if not fields_:
                            continue
                        if len(fields_) != len(header):
                            yield reader.line_num, _Malformed(len(fields_), len(header))
                        else:
                            yield reader.line_num, dict(zip(header, fields_, strict=True))
                except (csv.Error, UnicodeDecodeError, EOFError, OSError, zlib.error) as error:
                    raise ScenarioError(
                        "file", str(error), "readable CSV", source=source, row=reader.line_num
                    ) from None

            yield header, rows()
        except (csv.Error, UnicodeDecodeError, EOFError, OSError, zlib.error) as error:
            raise ScenarioError("file", str(error), "readable CSV", source=source) from None


def _parquet_records(path: Path) -> Iterator[tuple[list[str], Iterator[tuple[int, Any]]]]:
    source = str(path)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ScenarioError(
            "trips", source, "the optional pyarrow package to read Parquet: "
            "pip install 'savmarl[parquet]'", source=source,
        ) from None  # fmt: skip
    try:
        parquet = pq.ParquetFile(path)
        header = list(parquet.schema_arrow.names)
    except (OSError, pa.ArrowException) as error:
        raise ScenarioError("file", str(error), "a readable Parquet file", source=source) from None

    def rows() -> Iterator[tuple[int, Any]]:
        row = 0
        try:
            for batch in parquet.iter_batches(batch_size=BATCH):
                columns = {}
                for name, column in zip(batch.schema.names, batch.columns, strict=True):
                    if pa.types.is_timestamp(column.type):
                        # nanosecond stamps need pandas to become Python objects; microseconds not
                        column = column.cast(pa.timestamp("us", column.type.tz), safe=False)
                    columns[name] = column.to_pylist()
                for k in range(batch.num_rows):
                    row += 1
                    yield row, {name: values[k] for name, values in columns.items()}
        except (OSError, pa.ArrowException) as error:
            raise ScenarioError(
                "file", str(error), "a readable Parquet file", source=source, row=row
            ) from None

    yield header, rows()


def _is_parquet(path: Path) -> bool:
    if path.suffix.lower() in (".parquet", ".pq"):
        return True
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"PAR1"
    except OSError:
        return False


def _read_records(
    path: Path, schema: str, index: dict[int, int], tally: _Tally, ids: set, strict: bool
) -> None:
    source = str(path)
    if not path.is_file():
        raise ScenarioError("file", source, "a trip-record file", source=source)
    opened = _parquet_records(path) if _is_parquet(path) else _csv_records(path)
    for header, rows in opened:
        columns = _columns(header, schema, source)
        batch = _Batch()
        for row_number, row in rows:
            tally.records += 1
            outcome = _record(row, columns, schema, index, ids)
            if isinstance(outcome[0], str):  # (reason, column, value): set aside
                reason, column, value = outcome
                if strict:
                    raise ScenarioError(
                        column, value, f"a usable record (set aside as {reason}; --strict)",
                        source=source, row=row_number,
                    )  # fmt: skip
                tally.bad[reason] += 1
                if len(tally.examples[reason]) < 3:
                    tally.examples[reason].append(
                        f"{path.name} row {row_number}: {column} = {value!r}"
                    )
                continue
            when, o, d, duration, distance = outcome
            if distance == 0:
                tally.zero_distance += 1
                distance = math.nan
            tally.used += 1
            tally.days[when.weekday()].add(when.date())
            batch.hour_of_week.append(when.weekday() * HOURS_PER_DAY + when.hour)
            batch.origin.append(o)
            batch.destination.append(d)
            batch.duration.append(duration)
            batch.distance.append(distance)
            if len(batch.origin) >= BATCH:
                batch.flush(tally)
        batch.flush(tally)


def _record(
    row: Any, columns: dict[str, str], schema: str, index: dict[int, int], ids: set
) -> tuple[Any, ...]:
    """(time, origin, destination, minutes or nan, km or nan), or (reason, column, value)."""
    if isinstance(row, _Malformed):
        return "malformed_row", "row", f"{row.fields} fields for {row.columns} columns"
    if "id" in columns:
        trip_id = row[columns["id"]]
        if trip_id is not None and str(trip_id).strip() != "":
            key = str(trip_id).strip()
            if key in ids:
                return "duplicate_id", columns["id"], trip_id
            ids.add(key)
    departure = _time(row[columns["departure"]])
    if departure is None:
        return "unparsable_time", columns["departure"], row[columns["departure"]]
    arrival = None
    if schema == "tlc":
        arrival = _time(row[columns["arrival"]])
        if arrival is None:
            return "unparsable_time", columns["arrival"], row[columns["arrival"]]
    zones = []
    for role in ("origin", "destination"):
        zone_id = _int(row[columns[role]])
        if zone_id is None or zone_id not in index:
            return "unknown_zone", columns[role], row[columns[role]]
        zones.append(index[zone_id])
    duration = math.nan
    if arrival is not None:
        try:
            duration = (arrival - departure).total_seconds() / 60.0
        except TypeError:  # one time with an offset, one without
            return "unparsable_time", columns["arrival"], row[columns["arrival"]]
    elif "duration_min" in columns and _present(row[columns["duration_min"]]):
        value = _float(row[columns["duration_min"]])
        if value is None or not math.isfinite(value):
            return "bad_duration", columns["duration_min"], row[columns["duration_min"]]
        duration = value
    if duration < 0:
        column = columns.get("arrival", columns.get("duration_min"))
        return "negative_duration", column, row[column]
    if duration == 0:
        column = columns.get("arrival", columns.get("duration_min"))
        return "zero_duration", column, row[column]
    distance = math.nan
    for role, scale in (("distance_mi", KM_PER_MILE), ("distance_km", 1.0)):
        if role in columns and _present(row[columns[role]]):
            value = _float(row[columns[role]])
            if value is None or not math.isfinite(value) or value < 0:
                return "bad_distance", columns[role], row[columns[role]]
            distance = value * scale
    return departure, zones[0], zones[1], duration, distance


def _present(value: Any) -> bool:
    return value is not None and not (isinstance(value, str) and not value.strip())
