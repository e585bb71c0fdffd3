"""The two schemas of trip records: the column names of each role, and the types they may have.

A role (``departure``, ``origin``, ...) is what a column means to the import; each schema lists
the names a role's column may have, the first present winning. `resolve_columns` maps a file's
header to the roles; `COLUMN_TYPES` says which Parquet types can hold each role.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Protocol

import pyarrow as pa

from savmarl.errors import ScenarioError

SCHEMAS = ("tlc", "generic")
KM_PER_MILE = 1.609344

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


class CheckedFile(Protocol):
    """What `resolve_columns` names of the first file when another lacks a column."""

    path: Path
    columns: Mapping[str, str]


def resolve_columns(
    header: Sequence[str], schema: str, source: str, first: CheckedFile | None = None
) -> dict[str, str]:
    """Role -> the file's column name, for the roles present; a required one missing fails.

    ``first``, the first file of the import (a `TripFile`), is named in the error.
    """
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


def is_text(t: pa.DataType) -> bool:
    """A string column, of any of pyarrow's string types."""
    return pa.types.is_string(t) or pa.types.is_large_string(t) or _is_string_view(t)


def is_number(t: pa.DataType) -> bool:
    """An integer, floating-point or decimal column."""
    return pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_decimal(t)


_is_string_view = getattr(pa.types, "is_string_view", lambda t: False)  # pyarrow >= 16

COLUMN_TYPES: dict[str, tuple[str, Callable[[pa.DataType], bool]]] = {
    "departure": ("timestamp or text", lambda t: pa.types.is_timestamp(t) or is_text(t)),
    "arrival": ("timestamp or text", lambda t: pa.types.is_timestamp(t) or is_text(t)),
    "origin": ("integer, number or text", lambda t: is_number(t) or is_text(t)),
    "destination": ("integer, number or text", lambda t: is_number(t) or is_text(t)),
    "distance_mi": ("number or text", lambda t: is_number(t) or is_text(t)),
    "distance_km": ("number or text", lambda t: is_number(t) or is_text(t)),
    "duration_min": ("number or text", lambda t: is_number(t) or is_text(t)),
}
"""Role -> (what its Parquet column may be, in words; whether a type is one of those)."""
