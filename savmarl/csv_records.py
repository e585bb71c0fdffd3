"""One typed CSV reader: a CSV's rows as records of a dataclass, every column checked.

`read_records` is the one way the experiments read back what savmarl wrote: a run's
``weeks.csv`` and ``evaluation.csv``, an experiment's ``results.csv`` and ``evaluation.csv``.

Records may grow. A field with a default may be missing from an older file, and every row then
takes the default: a new KPI added with a default leaves every run already written readable.
A column the record does not know, or a field without a default the file lacks, is an error,
as is a value of the wrong type; the one `CsvRecordError` names the file, the row and column,
the value and what was expected.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import os
import re
import types
import typing
from collections.abc import Callable
from typing import Any, TypeVar

from savmarl.errors import SavmarlError
from savmarl.io import bounded_lines

R = TypeVar("R")
_PARSERS: dict[type, tuple[Callable[[str], Any], str]] = {
    int: (int, "an integer"),
    float: (float, "a number"),
    str: (str, "text"),
}
"""The column types a record may have, each with its parser and how an error names it."""


class CsvRecordError(SavmarlError):
    """A CSV that does not hold the records it should."""


@dataclasses.dataclass(frozen=True)
class _Column:
    parse: Callable[[str], Any]
    expected: str
    optional: bool
    """Whether the field takes None, written as an empty cell."""


@functools.cache
def _columns(record: type) -> dict[str, _Column]:
    """The columns of a record class, by field name, in field order."""
    # the annotations are strings under postponed evaluation: resolve them
    hints = typing.get_type_hints(record)
    columns = {}
    for field in dataclasses.fields(record):
        kind, optional = hints[field.name], False
        arguments = typing.get_args(kind)
        if isinstance(kind, types.UnionType) or typing.get_origin(kind) is typing.Union:
            if len(arguments) != 2 or type(None) not in arguments:
                raise TypeError(f"{record.__name__}.{field.name}: one type or X | None")
            kind, optional = next(a for a in arguments if a is not type(None)), True
        if kind not in _PARSERS:
            raise TypeError(f"{record.__name__}.{field.name}: a CSV column of int, float or str")
        parse, expected = _PARSERS[kind]
        columns[field.name] = _Column(parse, expected, optional)
    return columns


def _has_default(field: dataclasses.Field) -> bool:
    missing = dataclasses.MISSING
    return field.default is not missing or field.default_factory is not missing


_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
_CELL = re.compile(r"[-+.\w]{0,40}")


def _shown(text: str, pattern: re.Pattern[str], what: str) -> str:
    """``text`` quoted where it could be savmarl's own (a column name, a number or a word);
    otherwise a description: the file may not be savmarl's (a hard link to someone else's
    file), and its content stays out of the message."""
    return repr(text) if pattern.fullmatch(text) else f"a {what} savmarl does not write (not shown)"


def check_header(path: str | os.PathLike, header: list[str], record: type) -> None:
    """Every column a field of ``record``, every field without a default a column."""
    columns = _columns(record)
    unknown = [name for name in header if name not in columns]
    if unknown:
        raise CsvRecordError(
            f"{path}: unknown column {_shown(unknown[0], _COLUMN_NAME, 'column name')}, "
            f"expected only the fields of {record.__name__} ({', '.join(columns)})"
        )
    repeated = [name for name in header if header.count(name) > 1]
    if repeated:
        raise CsvRecordError(f"{path}: column {repeated[0]!r} appears twice")
    for field in dataclasses.fields(record):
        if field.name not in header and not _has_default(field):
            raise CsvRecordError(
                f"{path}: no column {field.name!r}, a field of {record.__name__} without a default"
            )


def read_records(path: str | os.PathLike, record: type[R]) -> list[R]:
    """The rows of the CSV at ``path`` as ``record`` dataclasses, in file order.

    Values are parsed by the fields' types (int, float, str, or one of them | None, where an
    empty cell is None); a float written by savmarl reads back exactly. A field with a default
    whose column the file lacks takes its default.

    The file is read through `savmarl.io.bounded_lines`: a FIFO or device is refused unread,
    and a line or a file beyond its limit is refused as it is read.
    """
    columns = _columns(record)
    lines = bounded_lines(path, f"{record.__name__} records")
    reader = csv.reader(lines, strict=True)
    number = 1
    try:
        header = next(reader, None)
        if header is None:
            raise CsvRecordError(f"{path}: empty, expected a header row of {record.__name__}")
        check_header(path, header, record)
        records = []
        # rows counted as a spreadsheet shows them: the header is row 1
        for number, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise CsvRecordError(
                    f"{path}, row {number}: {len(cells)} value(s), expected {len(header)} "
                    "(one per column of the header)"
                )
            values = {}
            for name, text in zip(header, cells, strict=True):
                column = columns[name]
                if column.optional and text == "":
                    values[name] = None
                    continue
                try:
                    values[name] = column.parse(text)
                except ValueError:
                    raise CsvRecordError(
                        f"{path}, row {number}, column {name!r}: got "
                        f"{_shown(text, _CELL, 'value')}, expected {column.expected}"
                    ) from None
            records.append(record(**values))
    except csv.Error as error:  # its messages name the problem, never the text
        raise CsvRecordError(
            f"{path}, near row {number}: not a CSV savmarl reads ({error})"
        ) from None
    finally:
        lines.close()
    return records


__all__ = ["CsvRecordError", "check_header", "read_records"]
