"""One value at a time: how a trip record's fields are read where the vectorised decoders
(`savmarl.scenario.trips.decoders`) do not recognise them, and what they must agree with.

The time constants are shared by the decoders and the tally: times are microseconds since
1970-01-01 of the local clock time.
"""

from __future__ import annotations

import datetime as dt
import math
from typing import Any

import numpy as np

EPOCH = dt.datetime(1970, 1, 1)
EPOCH_DATE = EPOCH.date()
US_PER_DAY = 86_400_000_000
US_PER_HOUR = 3_600_000_000
ONE_US = dt.timedelta(microseconds=1)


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
