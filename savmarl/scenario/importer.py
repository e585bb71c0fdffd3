"""Build a scenario from a city's own trip records and zone table (``savmarl scenario import``).

The records give the demand and the travel times; the zone table gives the zones; fleet,
parking and costs come from `ImportOptions` (command-line options or a TOML config file),
with the documented defaults of ``docs/importing.md``.

* **Demand.** Trips per hour of week and zone pair, divided by the number of days of that
  weekday present in the records: a mean rate for each day of the week.
* **Travel time.** By hour of day: the mean duration of the trips starting in that hour where
  there are any, else the pair's distance at ``fallback_speed_kmh``.
* **Distance.** The mean recorded distance of the pair's trips where there are any, else the
  straight line between centroids times ``detour_factor`` (inside a zone: half the distance to
  the nearest other centroid, times the detour factor).
* **Bad records.** A record that cannot be used is counted under its reason and reported,
  never dropped silently; ``strict=True`` raises on the first one instead.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ScenarioError
from savmarl.io import MAX_TEXT_BYTES, check_not_inside, parse_toml, read_bounded
from savmarl.scenario.folder import save_scenario
from savmarl.scenario.model import (
    DAY_NAMES,
    HOURS_PER_DAY,
    HOURS_PER_WEEK,
    MAX_COUNT,
    MAX_ZONES,
    Scenario,
    ValueOfTime,
    max_fleet,
    proportional_placement,
)
from savmarl.scenario.tables import check_new_zone_id, csv_rows
from savmarl.scenario.trips import (
    GENERIC_COLUMNS,
    KM_PER_MILE,
    REASONS,
    REQUIRED_ROLES,
    SCHEMAS,
    TLC_COLUMNS,
    Tally,
    TripReader,
    check_trip_files,
    expand_trip_paths,
    parse_float,
    parse_int,
)

EARTH_RADIUS_KM = 6371.0088
NPZ_COMPRESSLEVEL = 1
"""zlib level of an imported scenario's ``arrays.npz``: level 9 took 12-40 s on a big city's
demand (the import's largest cost), level 1 about 1 s, for a file about 1.5 times the size.
The arrays, and so the scenario's content digest, are the same at any level."""
__all__ = [
    "GENERIC_COLUMNS",
    "KM_PER_MILE",
    "REASONS",
    "REQUIRED_ROLES",
    "TLC_COLUMNS",
    "ImportOptions",
    "ImportReport",
    "ZoneTable",
    "import_to_folder",
    "import_trips",
    "read_zone_table",
]

ZONE_TABLE_COLUMNS = (
    "id",
    "name",
    "x_km",
    "y_km",
    "lat",
    "lon",
    "parking_spaces",
    "parking_fee_per_hour",
)


# ====================================================================================== options
@dataclass(frozen=True)
class ImportOptions:
    """Everything an import needs besides the records: fleet, parking, costs and estimates.

    Every field has a documented default (``docs/importing.md``); a TOML config file may set
    any of them by name, and command-line options override the file.
    """

    name: str | None = None
    """Scenario name; default: the output folder's name."""
    description: str = ""
    """Free text stored with the scenario."""
    fleet_size: int | None = None
    """SAVs; default: ``FLEET_PER_PEAK_VEHICLE_HOUR`` x the peak hour's occupied vehicle-hours."""
    spaces_per_vehicle: float = 1.5
    """Default parking: this many spaces per SAV, split over zones by their share of drop-offs."""
    parking_spaces: int | None = None
    """Spaces in every zone (overrides ``spaces_per_vehicle``); a zone-table column wins."""
    parking_fee_per_hour: float = 2.0
    """$ per vehicle-hour in every zone; a zone-table column wins."""
    energy_cost_per_km: float = 0.09
    """$ per km: gas at about $3.30/gal and 23 mpg, as in atlanta21."""
    max_wait_min: float = 30.0
    """Patience in minutes: Fagnant & Kockelman's 30-minute limit."""
    value_of_time: str = "lognormal"
    """``"lognormal"`` or ``"fixed"``."""
    value_of_time_median: float = 15.0
    """Median $/h: US DOT's 50% of hourly household income, about $14-19/h in the US."""
    value_of_time_sigma: float = 0.5
    """Log-space spread (0 for a fixed value of time)."""
    fallback_speed_kmh: float = 18.0
    """Speed for pairs and hours with no usable duration: a typical urban taxi speed."""
    detour_factor: float = 1.3
    """Road / straight-line distance where no trip distance is recorded."""
    fleet_per_peak_vehicle_hour: float = 1.5
    """The default fleet's margin over the peak hour's occupied vehicle-hours."""

    @classmethod
    def from_config(cls, path: str | os.PathLike[str], **overrides: Any) -> ImportOptions:
        """Options from a TOML file of ``key = value`` lines, then ``overrides`` (not None)."""
        source = str(path)
        try:
            data = parse_toml(read_bounded(path, "config").decode("utf-8"), source)
        except (OSError, UnicodeDecodeError) as error:
            raise ScenarioError(
                "config", str(error), "a readable TOML file", source=source
            ) from None
        except tomllib.TOMLDecodeError as error:
            raise ScenarioError("config", str(error), "valid TOML", source=source) from None
        known = {f.name for f in fields(cls)}
        for key, value in data.items():
            if key not in known:
                raise ScenarioError(
                    key, value, "no such option: known are " + ", ".join(sorted(known)),
                    source=source,
                )  # fmt: skip
        return cls(**{**data, **{k: v for k, v in overrides.items() if v is not None}})

    def check(self, source: str = "import options") -> None:
        """Reject the estimates' parameters that `Scenario` does not see."""
        for name in (
            "fallback_speed_kmh", "detour_factor", "spaces_per_vehicle",
            "fleet_per_peak_vehicle_hour",
        ):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(name, value, "a number", source=source)
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(name, value, "a finite number > 0", source=source)
            if value > OPTION_CAPS[name]:  # as the command's flags cap them
                raise ScenarioError(
                    name, value, f"a number at most {OPTION_CAPS[name]:g}", source=source
                )
        if self.detour_factor < 1:
            raise ScenarioError("detour_factor", self.detour_factor, "a number >= 1", source=source)
        for name in ("fleet_size", "parking_spaces"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
                raise ScenarioError(name, value, "an integer", source=source)
            high = max_fleet() if name == "fleet_size" else MAX_COUNT
            if value is not None and not 0 <= value <= high:
                raise ScenarioError(name, value, f"an integer in 0..{high}", source=source)
        if self.name is not None and (not isinstance(self.name, str) or not self.name.strip()):
            raise ScenarioError("name", self.name, "a non-empty string", source=source)


OPTION_CAPS = {
    "fallback_speed_kmh": 1000.0,
    "detour_factor": 10.0,
    "spaces_per_vehicle": 1000.0,
    "fleet_per_peak_vehicle_hour": 1000.0,
}
"""The largest value of each estimate's parameter (``--fallback-speed-kmh`` and
``--detour-factor`` as the flags cap them)."""


# ====================================================================================== report
@dataclass(frozen=True)
class ImportReport:
    """What an import read, used and set aside, and where its estimates came from."""

    records: int
    """Records read, bad ones included."""
    used: int
    """Records that went into the demand."""
    bad: dict[str, int]
    """Records set aside, by reason (every reason listed, zeros included)."""
    examples: dict[str, list[str]]
    """Up to three examples per reason: file, row and the offending value."""
    days_per_weekday: tuple[int, ...]
    """Days of each weekday (Mon first) present in the used records: the demand's divisors."""
    first_day: str | None
    last_day: str | None
    travel_time_from_trips: int
    """(hour, origin, destination) cells timed from trip durations."""
    travel_time_fallback: int
    """Cells timed as distance at the fallback speed."""
    distance_from_trips: int
    """Zone pairs whose distance is the mean recorded distance."""
    distance_fallback: int
    """Zone pairs whose distance comes from the centroids."""
    zero_distance: int
    """Used records whose recorded distance was 0, left out of the distance estimate only."""
    fleet_size: int
    fleet_rule: str
    """How the fleet size was chosen."""

    @property
    def bad_total(self) -> int:
        """Records set aside, all reasons together."""
        return sum(self.bad.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {**asdict(self), "bad_total": self.bad_total}

    def format(self) -> str:
        """A short text report."""
        share = self.bad_total / self.records if self.records else 0.0
        lines = [
            f"records read: {self.records:,}; used: {self.used:,}; set aside: "
            f"{self.bad_total:,} ({share:.2%})",
        ]
        for reason in REASONS:
            if self.bad[reason]:
                lines.append(f"  {reason:<18} {self.bad[reason]:>10,}")
                lines += [f"      e.g. {example}" for example in self.examples[reason]]
        days = "  ".join(f"{d} {c}" for d, c in zip(DAY_NAMES, self.days_per_weekday, strict=True))
        lines.append(f"days per weekday ({self.first_day} to {self.last_day}): {days}")
        missing = [d for d, c in zip(DAY_NAMES, self.days_per_weekday, strict=True) if c == 0]
        if missing:
            lines.append(f"  no records on {', '.join(missing)}: demand on those days is 0")
        cells = self.travel_time_from_trips + self.travel_time_fallback
        pairs = self.distance_from_trips + self.distance_fallback
        lines.append(
            f"travel times: {self.travel_time_from_trips:,} of {cells:,} hour-pair cells from "
            f"trip durations, {self.travel_time_fallback:,} at the fallback speed"
        )
        lines.append(
            f"distances: {self.distance_from_trips:,} of {pairs:,} pairs from recorded "
            f"distances, {self.distance_fallback:,} from centroids"
            + (f"; {self.zero_distance:,} zero distances not used" if self.zero_distance else "")
        )
        lines.append(f"fleet: {self.fleet_size:,} SAVs ({self.fleet_rule})")
        return "\n".join(lines)


# ====================================================================================== zones
@dataclass(frozen=True)
class ZoneTable:
    """A zone table read from CSV: ids, names, centroids in km, optional per-zone parking."""

    source: str
    ids: tuple[int, ...]
    names: tuple[str, ...]
    centroids_km: np.ndarray
    parking_spaces: np.ndarray | None
    parking_fee_per_hour: np.ndarray | None
    lines: tuple[int, ...]
    projected: bool
    """True if the centroids were given as lat/lon and projected to km."""


def read_zone_table(path: str | os.PathLike[str]) -> ZoneTable:
    """Read a zone table: ``id``, ``name``, and ``x_km``/``y_km`` or ``lat``/``lon``.

    Latitude and longitude are projected to km on a plane tangent at the zones' mean position
    (equirectangular), which is accurate to well under 1% across a city. Optional columns
    ``parking_spaces`` and ``parking_fee_per_hour`` set those per zone.
    """
    path = Path(path)
    source = str(path)
    # a zone table is small: its text is capped, and its rows counted before any array of
    # their number squared is allocated
    rows = list(csv_rows(path, ZONE_TABLE_COLUMNS, required=("id", "name"), limit=MAX_TEXT_BYTES))
    if len(rows) > MAX_ZONES:
        raise ScenarioError(
            "id", f"{len(rows)} zones", f"at most {MAX_ZONES} zone rows (docs/reliability.md)",
            source=source, row=rows[MAX_ZONES][0],
        )  # fmt: skip
    header = rows[0][1] if rows else {}
    columns = set(header)
    xy, latlon = {"x_km", "y_km"} <= columns, {"lat", "lon"} <= columns
    if xy == latlon:
        raise ScenarioError(
            "centroid",
            ", ".join(sorted(columns & {"x_km", "y_km", "lat", "lon"})) or "no centroid columns",
            "either x_km and y_km, or lat and lon",
            source=source,
        )
    ids: list[int] = []
    names: list[str] = []
    points: list[tuple[float, float]] = []
    lines: list[int] = []
    seen: dict[int, int] = {}
    for line, row in rows:
        zone_id = parse_int(row["id"])
        if zone_id is None or not 0 <= zone_id < 2**63:  # ids are looked up as int64
            raise ScenarioError(
                "id", row["id"], "an integer zone id >= 0 and < 2**63", source=source, row=line
            )
        check_new_zone_id(zone_id, seen, source, line)
        a, b = ("x_km", "y_km") if xy else ("lat", "lon")
        first, second = parse_float(row[a]), parse_float(row[b])
        for column, value in ((a, first), (b, second)):
            if value is None or not math.isfinite(value):
                raise ScenarioError(column, row[column], "a number", source=source, row=line)
        if latlon and not (-90 <= first <= 90 and -180 <= second <= 180):
            raise ScenarioError(
                "lat, lon", f"{row['lat']}, {row['lon']}", "degrees within -90..90, -180..180",
                source=source, row=line,
            )  # fmt: skip
        ids.append(zone_id)
        names.append(row["name"])
        points.append((first, second))
        lines.append(line)
    if not ids:
        raise ScenarioError("id", "no zones", "at least one zone row", source=source)
    coords = np.array(points, dtype=np.float64)
    if latlon:
        lat0, lon0 = np.radians(coords.mean(axis=0))
        lat, lon = np.radians(coords[:, 0]), np.radians(coords[:, 1])
        coords = EARTH_RADIUS_KM * np.stack([(lon - lon0) * math.cos(lat0), lat - lat0], axis=1)
    optional = {}
    for column in ("parking_spaces", "parking_fee_per_hour"):
        if column in columns:
            values = []
            for line, row in rows:
                value = parse_float(row[column])
                if value is None:
                    raise ScenarioError(column, row[column], "a number", source=source, row=line)
                values.append(value)
            optional[column] = np.array(values)
    return ZoneTable(
        source=source,
        ids=tuple(ids),
        names=tuple(names),
        centroids_km=coords,
        parking_spaces=optional.get("parking_spaces"),
        parking_fee_per_hour=optional.get("parking_fee_per_hour"),
        lines=tuple(lines),
        projected=latlon,
    )


# ====================================================================================== build
def import_trips(
    trips: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    zones: str | os.PathLike[str],
    *,
    schema: str = "tlc",
    strict: bool = False,
    options: ImportOptions | None = None,
    options_source: str = "import options",
    progress: Callable[[int, int, int], None] | None = None,
) -> tuple[Scenario, ImportReport]:
    """Build a scenario from trip records (CSV, CSV.gz or Parquet files) and a zone table.

    ``trips`` is a file, a folder (every file in it) or a glob pattern, or a sequence of
    them; the files may mix CSV and Parquet. Every file is checked before a record is read.
    The records are read in batches, so memory does not grow with them. ``progress``, if
    given, is called after every batch with (records so far, bytes read, bytes in all files).

    Returns the scenario and the report of what was used and set aside. Raises
    `ScenarioError` for an unusable file or option, and, with ``strict``, for the first bad
    record.
    """
    if schema not in SCHEMAS:
        raise ScenarioError("schema", schema, "'tlc' or 'generic'", source=options_source)
    options = options or ImportOptions()
    options.check(options_source)
    items = [trips] if isinstance(trips, (str, os.PathLike)) else list(trips)
    table = read_zone_table(zones)
    files = check_trip_files(expand_trip_paths(items), schema)
    tally = TripReader(table.ids, schema, strict, progress).read(files)
    return build_scenario(tally, table, options, options_source, str(files[0].path))


def build_scenario(
    tally: Tally, table: ZoneTable, options: ImportOptions, options_source: str, first: str
) -> tuple[Scenario, ImportReport]:
    """The scenario and the report from the records' sums (``first``: the first trip file)."""
    n = len(table.ids)
    if tally.used == 0:
        raise ScenarioError(
            "trips", f"{tally.records} records, none usable", "at least one usable record",
            source=first,
        )  # fmt: skip

    days = tally.days_per_weekday().astype(np.float64)
    divisor = np.repeat(np.maximum(days, 1.0), HOURS_PER_DAY)[:, None, None]
    # in place: the counts are not needed again, and a year of a big city's demand is large
    demand = np.divide(tally.counts, divisor, out=tally.counts)  # no days: no counts either

    distance, from_trips = _distance(tally, table, options.detour_factor)
    timed = tally.duration_n > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        # in place, as the counts: the sums are not needed again
        mean_duration = np.divide(tally.duration_sum, tally.duration_n, out=tally.duration_sum)
    fallback = np.broadcast_to(distance / options.fallback_speed_kmh * 60.0, timed.shape)
    travel_time = np.where(timed, mean_duration, fallback)

    fleet, rule = _fleet(options, demand, travel_time)
    spaces = _spaces(options, table, demand, fleet)
    fees = (
        table.parking_fee_per_hour
        if table.parking_fee_per_hour is not None
        else np.full(n, float(options.parking_fee_per_hour))
    )
    name = options.name or "imported"
    try:
        value_of_time = ValueOfTime(
            options.value_of_time, options.value_of_time_median, options.value_of_time_sigma
        )
        initial = proportional_placement(fleet, demand.sum(axis=(0, 2)), spaces)
        scenario = Scenario(
            name=name,
            zone_ids=table.ids,
            zone_names=table.names,
            centroids_km=table.centroids_km,
            travel_time_min=travel_time,
            distance_km=distance,
            demand_per_hour=demand,
            parking_spaces=spaces,
            parking_fee_per_hour=fees,
            fleet_size=fleet,
            initial_vehicles=initial,
            value_of_time=value_of_time,
            energy_cost_per_km=options.energy_cost_per_km,
            max_wait_min=options.max_wait_min,
            description=options.description,
        )
    except ScenarioError as error:
        raise _relocate(error, table, options_source) from None
    first_day, last_day = tally.day_range()
    report = ImportReport(
        records=tally.records,
        used=tally.used,
        bad=dict(tally.bad),
        examples={k: list(v) for k, v in tally.examples.items()},
        days_per_weekday=tuple(int(d) for d in days),
        first_day=first_day,
        last_day=last_day,
        travel_time_from_trips=int(timed.sum()),
        travel_time_fallback=int((~timed).sum()),
        distance_from_trips=int(from_trips.sum()),
        distance_fallback=int((~from_trips).sum()),
        zero_distance=tally.zero_distance,
        fleet_size=fleet,
        fleet_rule=rule,
    )
    return scenario, report


def _relocate(error: ScenarioError, table: ZoneTable, options_source: str) -> ScenarioError:
    """Point an error at the zone table's line where the zone is to blame."""
    zone_fields = {"zone_ids": "id", "zone_names": "name", "centroids_km": "x_km, y_km",
                   "parking_spaces": "parking_spaces",
                   "parking_fee_per_hour": "parking_fee_per_hour"}  # fmt: skip
    if error.field in zone_fields:
        from_table = error.field != "parking_spaces" or table.parking_spaces is not None
        from_table &= (
            error.field != "parking_fee_per_hour" or table.parking_fee_per_hour is not None
        )
        if from_table:
            row = error.row[0] if isinstance(error.row, tuple) else error.row
            line = table.lines[row] if isinstance(row, int) else None
            return ScenarioError(
                zone_fields[error.field], error.value, error.expected, source=table.source,
                row=line,
            )  # fmt: skip
    return ScenarioError(error.field, error.value, error.expected, source=options_source)


def _distance(tally: Tally, table: ZoneTable, detour: float) -> tuple[np.ndarray, np.ndarray]:
    centroids = table.centroids_km
    n = len(centroids)
    straight = np.linalg.norm(centroids[:, None, :] - centroids[None, :, :], axis=-1)
    if n > 1:
        others = straight + np.diag(np.full(n, np.inf))
        np.fill_diagonal(straight, 0.5 * others.min(axis=1))
    else:
        straight[0, 0] = 1.0  # one zone: no neighbour to size it by
    from_trips = tally.distance_n > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        recorded = tally.distance_sum / tally.distance_n
    distance = np.where(from_trips, recorded, detour * straight)
    zero = np.argwhere(distance <= 0)
    if zero.size:
        i, j = (int(k) for k in zero[0])
        raise ScenarioError(
            "x_km, y_km",
            f"zones {table.ids[i]} and {table.ids[j]} at the same centroid",
            "distinct centroids, so that the distance between zones without recorded trip "
            "distances can be estimated",
            source=table.source,
            row=table.lines[i],
        )
    return distance, from_trips


def _fleet(options: ImportOptions, demand: np.ndarray, travel_time: np.ndarray) -> tuple[int, str]:
    if options.fleet_size is not None:
        return options.fleet_size, "as set"
    busy = np.empty(HOURS_PER_WEEK)
    for start in range(0, HOURS_PER_WEEK, HOURS_PER_DAY):  # a day at a time: less memory
        day = slice(start, start + HOURS_PER_DAY)
        busy[day] = (demand[day] * travel_time).sum(axis=(1, 2))
    busy /= 60.0
    wanted = options.fleet_per_peak_vehicle_hour * busy.max()
    if not wanted <= max_fleet():  # also an infinite product: refused, not overflowed
        raise ScenarioError(
            "fleet_per_peak_vehicle_hour", options.fleet_per_peak_vehicle_hour,
            f"a margin giving at most {max_fleet()} vehicles (it gives {wanted:.3g}); set "
            "fleet_size instead",
        )  # fmt: skip
    fleet = max(1, math.ceil(wanted))
    return fleet, (
        f"default: {options.fleet_per_peak_vehicle_hour:g} x the peak hour's "
        f"{busy.max():,.0f} occupied vehicle-hours"
    )


def _spaces(options: ImportOptions, table: ZoneTable, demand: np.ndarray, fleet: int) -> np.ndarray:
    n = len(table.ids)
    if table.parking_spaces is not None:
        return table.parking_spaces
    if options.parking_spaces is not None:
        return np.full(n, options.parking_spaces)
    total = max(fleet, math.ceil(options.spaces_per_vehicle * fleet))
    drop_offs = demand.sum(axis=(0, 1))
    return proportional_placement(total, drop_offs, np.full(n, total))


def import_to_folder(
    trips: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    zones: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    schema: str = "tlc",
    strict: bool = False,
    options: ImportOptions | None = None,
    options_source: str = "import options",
    arrays: str = "npz",
    progress: Callable[[int, int, int], None] | None = None,
) -> tuple[Scenario, ImportReport]:
    """`import_trips`, then write the scenario folder ``out`` (named after it by default)."""
    options = options or ImportOptions()
    if options.name is None:
        options = ImportOptions(**{**asdict(options), "name": Path(out).resolve().name})
    items = [trips] if isinstance(trips, (str, os.PathLike)) else list(trips)
    trip_paths = expand_trip_paths(items)
    inputs = [*trip_paths, Path(zones)]
    if Path(options_source).is_file():
        inputs.append(Path(options_source))
    check_not_inside(out, inputs)  # before reading: an import may take minutes
    if not options.description:
        names = [p.name for p in trip_paths]
        if len(names) > 4:  # a year of monthly files: the first, the last and how many
            names = [names[0], "...", f"{names[-1]} ({len(names)} files)"]
        options = ImportOptions(
            **{
                **asdict(options),
                "description": f"Imported by savmarl from {', '.join(names)} "
                f"({schema} schema) and {Path(zones).name}.",
            }
        )
    scenario, report = import_trips(
        items, zones, schema=schema, strict=strict, options=options,
        options_source=options_source, progress=progress,
    )  # fmt: skip
    save_scenario(scenario, out, arrays=arrays, keep=inputs, compresslevel=NPZ_COMPRESSLEVEL)
    return scenario, report
