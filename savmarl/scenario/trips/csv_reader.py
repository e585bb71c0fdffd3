"""CSV trip records (plain or gzip), read a block at a time in memory that does not grow with them.

pyarrow's CSV parser splits the fields of `CSV_BLOCK` bytes of whole lines at a time. A block
with a quote character, a lone carriage return or a NUL byte, where pyarrow's parser and
Python's ``csv`` module could disagree, is read from there on with the ``csv`` module, as every
record was read before the fast path existed.
"""

from __future__ import annotations

import codecs
import csv
import io
import zlib
from collections.abc import Iterator
from typing import Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from savmarl.errors import ScenarioError
from savmarl.scenario.trips.batch import BATCH, Batch, Position
from savmarl.scenario.trips.files import TripFile, open_csv

CSV_BLOCK = 4 << 20
MAX_LINE_BYTES = 16 << 20
"""The longest line a trip file may hold (16 MiB; a trip record is under 1 KB): a longer one
is refused as it is read, before a line of gigabytes is held whole."""


def _too_long(source: str, line: int) -> ScenarioError:
    return ScenarioError(
        "line", f"over {MAX_LINE_BYTES} bytes", f"lines of at most {MAX_LINE_BYTES} bytes (a trip "
        "record is a short line)", source=source, row=line,
    )  # fmt: skip


"""Bytes of CSV text parsed at a time (about 70,000 TLC records)."""
MAX_RECORD_LINES = 100
"""The most lines one record's quoted field may span before its opening quote is taken as stray."""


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


def csv_batches(trip_file: TripFile, at: Position) -> Iterator[Batch]:
    """The records of a checked CSV file: blocks of whole lines parsed by pyarrow, their line
    numbers counted with numpy; ``at`` is told the bytes read so far."""
    path, header = trip_file.path, list(trip_file.header)
    source = str(path)
    # the last column of a repeated name wins, as in a dict built from the row
    where = {name: i for i, name in enumerate(header)}
    wanted = {role: where[name] for role, name in trip_file.columns.items()}
    with open_csv(path, trip_file.kind) as (file, stream):
        try:
            data = stream.read(CSV_BLOCK)
            bom = 3 if data.startswith(codecs.BOM_UTF8) else 0
            end = data.find(b"\n")
            while end < 0:  # a header longer than a block
                if len(data) > MAX_LINE_BYTES:
                    raise _too_long(source, 1)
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
                yield from _python_batches(whole, source, wanted, 0, None)
                return
            carry, line = data[end + 1 :], 1  # the line last read
            while True:
                more = stream.read(CSV_BLOCK)
                data = carry + more
                if not data:
                    break
                cut = len(data) if not more else data.rfind(b"\n") + 1
                if cut == 0:  # a line longer than a block
                    if len(data) > MAX_LINE_BYTES:
                        raise _too_long(source, line + 1)
                    carry = data
                    continue
                block, carry = data[:cut], data[cut:]
                batch = None
                if not _needs_python(block):
                    batch = _arrow_block(block, source, header, wanted, line)
                if batch is None:  # from here on the csv module reads the file
                    rest = _Chain(block + carry, stream)
                    width = len(header)
                    yield from _python_batches(rest, source, wanted, line, width)
                    return
                line += batch[1]
                at(file.tell())
                if len(batch[0].lines):
                    yield batch[0]
                if not more:
                    break
        except (OSError, EOFError, zlib.error) as error:
            raise ScenarioError("file", str(error), "readable CSV", source=source) from None
    at(trip_file.size)


def _arrow_block(
    block: bytes, source: str, header: list[str], wanted: dict[str, int], line: int
) -> tuple[Batch, int] | None:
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
    return Batch(record_lines, malformed, fields, data), n_lines


def _python_batches(
    raw: io.RawIOBase, source: str, wanted: dict[str, int], line: int, width: int | None
) -> Iterator[Batch]:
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
) -> Batch:
    data = {role: pa.array(v, type=pa.string()) for role, v in values.items()}
    return Batch(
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
