"""Readers of the small text tables scenarios are made of, shared by scenario folders and the
importer: one way to read a file, split CSV rows, check a header and parse a cell, with every
problem raised as a `ScenarioError` naming the file, the line and the column.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
from collections.abc import Iterator
from pathlib import Path

from savmarl.errors import ScenarioError
from savmarl.scenario.model import MAX_COUNT


def read_text(path: Path, what: str) -> str:
    """A text file's contents (UTF-8, with or without a BOM; ``.gz`` files decompressed)."""
    if not path.is_file():
        raise ScenarioError("file", str(path), f"the {what} file {path.name}", source=str(path))
    try:
        data = path.read_bytes()
        if path.suffix == ".gz":
            data = gzip.decompress(data)
        return data.decode("utf-8-sig")  # spreadsheets often write a BOM
    except UnicodeDecodeError as error:
        raise ScenarioError(
            "file",
            f"bytes not UTF-8 at offset {error.start}",
            "a UTF-8 text file",
            source=str(path),
        ) from None
    except (OSError, EOFError, gzip.BadGzipFile) as error:
        raise ScenarioError("file", str(error), "a readable file", source=str(path)) from None


def csv_rows(
    path: Path, columns: tuple[str, ...], required: tuple[str, ...] | None = None
) -> Iterator[tuple[int, dict[str, str]]]:
    """(line number, row) pairs of a CSV file whose header holds ``columns``, each once.

    Every column is required unless ``required`` names the ones that are.

    Blank lines and lines starting with ``#`` are skipped; leading spaces after commas are
    ignored, so a hand-aligned file reads as expected.
    """
    source = str(path)
    text = without_comments(read_text(path, "CSV"))
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True, strict=True)
    header: list[str] | None = None
    try:
        for fields in reader:
            if not fields or (len(fields) == 1 and not fields[0].strip()):
                continue
            if header is None:
                header = [f.strip() for f in fields]
                check_header(header, columns, source, reader.line_num, required)
                continue
            if len(fields) != len(header):
                raise ScenarioError(
                    "row",
                    f"{len(fields)} fields",
                    f"{len(header)} fields, one per column ({', '.join(header)}): is the row "
                    "or the file truncated?",
                    source=source,
                    row=reader.line_num,
                )
            yield reader.line_num, dict(zip(header, fields, strict=True))
    except csv.Error as error:
        raise ScenarioError(
            "csv", str(error), "well-formed CSV", source=source, row=reader.line_num
        ) from None
    if header is None:
        raise ScenarioError("header", "an empty file", ", ".join(columns), source=source)


def without_comments(text: str) -> str:
    """Blank out the lines that start with ``#`` outside a quoted field, keeping the numbering.

    Done before CSV parsing, so that quotes and commas in a comment are not parsed.
    """
    lines = []
    inside = False  # within a quoted field that spans lines
    for line in io.StringIO(text, newline=""):  # split exactly as the CSV reader will
        if not inside and line.lstrip().startswith("#"):
            lines.append(line[len(line.rstrip("\r\n")) :])  # only the line ending remains
            continue
        lines.append(line)
        if line.count('"') % 2:
            inside = not inside
    return "".join(lines)


def check_header(
    header: list[str],
    columns: tuple[str, ...],
    source: str,
    line: int,
    required: tuple[str, ...] | None = None,
) -> None:
    """Every header name is one of ``columns``, given once; every required column is there."""
    for name in header:
        if name not in columns:
            raise ScenarioError(
                name,
                "an unknown column",
                f"only the columns {', '.join(columns)} (units are fixed by the column names)",
                source=source,
                row=line,
            )
        if header.count(name) > 1:
            raise ScenarioError(name, "a repeated column", "each column once", source=source)
    for name in columns if required is None else required:
        if name not in header:
            raise ScenarioError(name, "a missing column", "this column", source=source, row=line)


def number(text: str, column: str, source: str, line: int) -> float:
    """A number cell."""
    try:
        return float(text.strip())
    except ValueError:
        raise ScenarioError(column, text, "a number", source=source, row=line) from None


def count(text: str, column: str, source: str, line: int) -> float:
    """A count column; fractions are left for `Scenario` to reject as "whole numbers"."""
    value = number(text, column, source, line)
    if math.isfinite(value) and abs(value) > MAX_COUNT:
        raise ScenarioError(column, text, f"a count at most {MAX_COUNT}", source=source, row=line)
    return value


def check_new_zone_id(zone_id: int, seen: dict[int, int], source: str, line: int) -> None:
    """A zone id seen for the first time in a table; ``seen`` maps ids to their lines."""
    if zone_id in seen:
        raise ScenarioError(
            "id", zone_id, f"unique zone ids (also on line {seen[zone_id]})",
            source=source, row=line,
        )  # fmt: skip
    seen[zone_id] = line


def zone_id(text: str, column: str, source: str, line: int) -> int:
    """An integer zone-id cell."""
    try:
        return int(text.strip())
    except ValueError:
        raise ScenarioError(column, text, "an integer zone id", source=source, row=line) from None
