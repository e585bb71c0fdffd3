"""Readers of the small text tables scenarios are made of, shared by scenario folders and the
importer: one way to read a file, split CSV rows, check a header and parse a cell, with every
problem raised as a `ScenarioError` naming the file, the line and the column.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
from collections.abc import Iterator
from pathlib import Path

from savmarl.errors import ScenarioError
from savmarl.io import check_regular_file, read_at_most
from savmarl.scenario.model import MAX_COUNT
from savmarl.validation import memory_budget


def text_limit() -> int:
    """The most bytes a scenario table may hold, decompressed: a quarter of the memory budget
    (its text, as bytes and decoded, and what is parsed from it must fit)."""
    return memory_budget() // 4


def read_text(path: Path, what: str, limit: int | None = None) -> str:
    """A text file's contents (UTF-8, with or without a BOM; ``.gz`` files decompressed), at
    most ``limit`` bytes decompressed (default `text_limit`): a gzip bomb is refused as its
    output passes the limit, not after."""
    why = (
        "a quarter of the memory budget, SAVMARL_MEMORY_BUDGET" if limit is None
        else "the limit for such a file"
    )  # fmt: skip
    limit = text_limit() if limit is None else limit
    if not path.is_file():
        raise ScenarioError("file", str(path), f"the {what} file {path.name}", source=str(path))
    try:
        check_regular_file(path, what)
        with open(path, "rb") as raw:
            if path.suffix == ".gz":
                with gzip.GzipFile(fileobj=raw) as handle:
                    data = read_at_most(handle, limit)
            else:
                data = read_at_most(raw, limit)
        if len(data) > limit:
            raise ScenarioError(
                "file", f"over {limit} bytes{' decompressed' if path.suffix == '.gz' else ''}",
                f"a {what} file of at most {limit} bytes ({why})", source=str(path),
            )  # fmt: skip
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
    path: Path,
    columns: tuple[str, ...],
    required: tuple[str, ...] | None = None,
    limit: int | None = None,
) -> Iterator[tuple[int, dict[str, str]]]:
    """(line number, row) pairs of a CSV file whose header holds ``columns``, each once.

    Every column is required unless ``required`` names the ones that are. The file holds at
    most ``limit`` bytes, decompressed (`read_text`).

    Blank lines and lines starting with ``#`` are skipped; leading spaces after commas are
    ignored, so a hand-aligned file reads as expected.
    """
    source = str(path)
    text = without_comments(read_text(path, "CSV", limit))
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
            # a header that is no column name at all may be another file's first line (a
            # hard link to a system file): it is not echoed
            plausible = re.fullmatch(r"[A-Za-z_][A-Za-z0-9_ ]{0,40}", name) is not None
            raise ScenarioError(
                name if plausible else "header",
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


NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
"""A decimal number as a cell holds it: no underscores (Python's float reads ``0_5`` as 5),
hex, ``inf`` or ``nan``."""


def number(text: str, column: str, source: str, line: int) -> float:
    """A number cell, parsed strictly (`NUMBER`)."""
    cell = text.strip()
    if NUMBER.fullmatch(cell) is None:
        raise ScenarioError(
            column, text, "a decimal number (digits, a point, an exponent)", source=source,
            row=line,
        )  # fmt: skip
    return float(cell)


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
    """An integer zone-id cell: decimal digits only (``int`` would read ``1_0`` as 10)."""
    cell = text.strip()
    if re.fullmatch(r"[+-]?\d{1,18}", cell) is None:
        raise ScenarioError(column, text, "an integer zone id", source=source, row=line)
    return int(cell)
