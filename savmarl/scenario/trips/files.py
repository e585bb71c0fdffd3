"""Trip-record files: which files ``--trips`` names, their form and header, checked before a
record is read.

`expand_trip_paths` expands ``--trips`` (files, folders, globs); `check_trip_files` checks every
file's form (`detect_kind`), header and column types, so that a bad file among twelve fails in a
second, not after an hour of reading the others.
"""

from __future__ import annotations

import codecs
import csv
import glob
import gzip
import io
import os
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import pyarrow as pa
import pyarrow.parquet as pq

from savmarl.errors import ScenarioError
from savmarl.io import MAX_LINE_BYTES
from savmarl.scenario.trips.schema import COLUMN_TYPES, resolve_columns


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


def detect_kind(path: Path) -> str:
    """The file's form, ``"csv"``, ``"csv.gz"`` or ``"parquet"``, from its first bytes (and its
    name where they say nothing); a file of no such form fails naming it."""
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
        kind = detect_kind(path)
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
            header = tuple(read_csv_header(path, kind))
        first = checked[0] if checked else None
        columns = resolve_columns(header, schema, source, first)
        if kind == "parquet":
            for role, name in columns.items():
                if role not in COLUMN_TYPES:
                    continue
                column_type = schema_arrow.field(name).type
                if pa.types.is_dictionary(column_type):  # categorical: read as its values
                    column_type = column_type.value_type
                what, usable = COLUMN_TYPES[role]
                if not usable(column_type) and not pa.types.is_null(column_type):
                    seen = types.get(role)
                    also = f" (as in {seen[1].name}: {seen[0]})" if seen else ""
                    raise ScenarioError(
                        name, f"a {column_type} column", f"a {what} column{also}", source=source
                    )
                types.setdefault(role, (column_type, path))
        checked.append(TripFile(path, kind, header, columns, path.stat().st_size, rows))
    return checked


def read_csv_header(path: Path, kind: str) -> list[str]:
    """The header row, read as the ``csv`` module reads it (a BOM is dropped)."""
    with open_csv(path, kind) as (_, raw):
        text = io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")
        try:
            header = next(csv.reader(_bounded_lines(text, path)), None)
        except (csv.Error, UnicodeDecodeError, EOFError, OSError, zlib.error) as error:
            raise ScenarioError("file", str(error), "readable CSV", source=str(path)) from None
    if header is None:
        raise ScenarioError("header", "an empty file", "a header row", source=str(path))
    return [h.strip() for h in header]


def _bounded_lines(text: io.TextIOWrapper, path: Path) -> Iterator[str]:
    """``text``'s lines, none read past `MAX_LINE_BYTES` characters: a gzip file whose first
    line expands to a gigabyte is refused at its first 16 MiB, not read whole."""
    while line := text.readline(MAX_LINE_BYTES + 1):
        if len(line) > MAX_LINE_BYTES:
            raise ScenarioError(
                "header", f"a line over {MAX_LINE_BYTES} characters",
                f"a header line of at most {MAX_LINE_BYTES} characters", source=str(path),
            )  # fmt: skip
        yield line


class open_csv:  # lower case: it reads as a function in a with statement
    """A CSV file's raw file (for its position) and the stream of its bytes (decompressed):
    ``with open_csv(path, kind) as (raw, stream)``; a file that cannot be opened fails naming it."""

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
