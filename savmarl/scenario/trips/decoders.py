"""Vectorised decoders: a batch's column of times, zone ids or numbers, read with numpy.

Each decoder reads the values the fast paths recognise (``2018-01-01 08:10:00``, digit-only
zone ids, plain decimals, Parquet timestamps and numbers) with numpy and pyarrow, and every other
value one by one with the scalar parsers of `savmarl.scenario.trips.values`, so that a record
reads exactly as the row-by-row reader that came before read it.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from savmarl.scenario.trips.schema import is_text
from savmarl.scenario.trips.values import (
    EPOCH,
    ONE_US,
    parse_float,
    parse_int,
    parse_time,
    present,
)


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
class Times:
    """A column of clock times, decoded."""

    ok: np.ndarray
    """Which records have a time."""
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


def decode_times(values: pa.Array) -> Times:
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
    elif is_text(values.type):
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
    return Times(ok, wall, python)


def durations(departure: Times, arrival: Times, out: np.ndarray) -> np.ndarray:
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


def decode_ints(values: pa.Array) -> tuple[np.ndarray, np.ndarray]:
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
    elif is_text(kind):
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


def decode_floats(values: pa.Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    if is_text(kind):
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
