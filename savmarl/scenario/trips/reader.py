"""`TripReader`: every record of the checked files checked, and the used ones added to a `Tally`.

The readers (`csv_reader`, `parquet_reader`) hand over batches of records; each batch is decoded
with the vectorised `decoders`, every record is checked in the order of `REASONS` (a record is
set aside under the first reason that applies, never dropped silently), and the used records
are added to the sums with numpy, in record order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from savmarl.errors import ScenarioError
from savmarl.scenario.model import HOURS_PER_DAY, HOURS_PER_WEEK
from savmarl.scenario.trips.batch import Batch
from savmarl.scenario.trips.csv_reader import csv_batches
from savmarl.scenario.trips.decoders import decode_floats, decode_ints, decode_times, durations
from savmarl.scenario.trips.files import TripFile
from savmarl.scenario.trips.parquet_reader import parquet_batches
from savmarl.scenario.trips.schema import KM_PER_MILE, REASONS
from savmarl.scenario.trips.tally import Tally
from savmarl.scenario.trips.values import US_PER_HOUR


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

    def read(self, files: Sequence[TripFile]) -> Tally:
        """Add every record of ``files`` to the tally, in order."""
        self.total_bytes = sum(f.size for f in files)
        for trip_file in files:
            start = self.done_bytes

            def at(done: int, start: int = start) -> None:
                self.done_bytes = start + done

            read = parquet_batches if trip_file.kind == "parquet" else csv_batches
            batches = read(trip_file, at)
            for batch in batches:
                self._add(batch, trip_file)
                if self.progress is not None:
                    self.progress(self.tally.records, self.done_bytes, self.total_bytes)
        # pyarrow keeps freed batches for reuse; the scenario is built next and needs the room
        pa.default_memory_pool().release_unused()
        return self.tally

    # ------------------------------------------------------------------ records
    def _add(self, batch: Batch, trip_file: TripFile) -> None:
        """Check every record of the batch and add the used ones to the tally."""
        tally, columns, schema = self.tally, trip_file.columns, self.schema
        data = batch.data
        m = len(next(iter(data.values())))
        checks: list[tuple[str, str, np.ndarray]] = []  # (reason, role, fails), in order
        if "id" in columns:
            checks.append(("duplicate_id", "id", self._duplicates(data["id"])))
        departure = decode_times(data["departure"])
        checks.append(("unparsable_time", "departure", ~departure.ok))
        arrival = None
        if schema == "tlc":
            arrival = decode_times(data["arrival"])
            checks.append(("unparsable_time", "arrival", ~arrival.ok))
        zones = []
        for role in ("origin", "destination"):
            values, ok = decode_ints(data[role])
            zone, known = self._zone(values)
            ok &= known
            zones.append(zone)
            checks.append(("unknown_zone", role, ~ok))
        duration = np.full(m, np.nan)
        if arrival is not None:
            mixed = durations(departure, arrival, duration)
            checks.append(("unparsable_time", "arrival", mixed))
            length_role = "arrival"
        elif "duration_min" in columns:
            value, given, ok = decode_floats(data["duration_min"])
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
                value, given, ok = decode_floats(data[role])
                checks.append(("bad_distance", role, given & ~(ok & (value >= 0))))
                distance = np.where(given, value * scale, distance)
        # the first check a record fails is its reason
        first = np.full(m, len(checks), dtype=np.int64)
        for k in range(len(checks) - 1, -1, -1):
            fails = checks[k][2]
            if fails.any():  # most checks fail no record
                first[fails] = k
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
        records = (departure.wall, zones[0], zones[1], duration, distance)
        if not used.all():
            records = tuple(column[used] for column in records)
        self._sum(*records)

    def _set_aside(
        self,
        batch: Batch,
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
        cells = n * n
        # one division of the times, then whole hours: integer division by a constant is fast,
        # a remainder is not
        hours = np.floor_divide(wall, US_PER_HOUR)
        day = np.floor_divide(hours, HOURS_PER_DAY)
        hour = hours - day * HOURS_PER_DAY
        # 1970-01-01 00:00, a Thursday, is hour 72 of its week (weeks start on Monday)
        shifted = hours + 3 * HOURS_PER_DAY
        hour_of_week = shifted - np.floor_divide(shifted, HOURS_PER_WEEK) * HOURS_PER_WEEK
        pair = origin * n + destination
        np.add.at(tally.counts.reshape(-1), hour_of_week * cells + pair, 1.0)
        timed = ~np.isnan(duration)
        cell = hour * cells + pair
        if not timed.all():
            cell, duration = cell[timed], duration[timed]
        np.add.at(tally.duration_sum.reshape(-1), cell, duration)
        np.add.at(tally.duration_n.reshape(-1), cell, 1.0)
        zero = distance == 0
        tally.zero_distance += int(np.count_nonzero(zero))
        known = ~np.isnan(distance) & ~zero
        if not known.all():
            pair, distance = pair[known], distance[known]
        np.add.at(tally.distance_sum.reshape(-1), pair, distance)
        # counts are whole numbers, exact in any order: one bincount of the pairs
        tally.distance_n += np.bincount(pair, minlength=cells).reshape(n, n)
        tally.used += len(wall)
        low, high = int(day.min()), int(day.max())
        if high - low < 1 << 20:
            present_days = np.flatnonzero(np.bincount(day - low)) + low
        else:
            present_days = np.unique(day)
        tally.days.update(present_days.tolist())
