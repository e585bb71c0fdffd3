"""Scenarios from RL4AMOD's city files (``savmarl scenario import --rl4amod``).

RL4AMOD (Tresca, Gammelli et al., MIT licence) ships each city as a JSON file and a table of
calibrated parameters per city. A city file holds:

* ``nlat``, ``nlon``: the grid the zones are numbered on, zones ``0 .. nlat * nlon - 1``;
* ``demand``: records ``{time_stamp, origin, destination, demand, travel_time, price}``. The
  time stamp is the minute of the day (1140 is 19:00), ``demand`` the expected requests in
  that minute before scaling, ``travel_time`` the trip's minutes and ``price`` its fare in $.
  Upstream sums ``demand x demand_ratio`` over the minutes of a step for the step's Poisson
  rate, and weighs prices and trip times by that demand;
* ``rebTime``: records ``{time_stamp, origin, destination, reb_time}``, the minutes of an
  empty leg by hour of day (here the time stamp is the hour);
* ``totalAcc``: records ``{hour, acc}``, the fleet by hour;
* ``topology_graph``: records ``{i, j}``, the zones' neighbour graph, which upstream's graph
  network passes messages over. Upstream rebalances between any two zones.

The calibrated parameters give per city ``demand_ratio`` (the demand's scale), ``json_hr``
(the hour the episodes start), ``beta`` and, for some cities, ``test_tstep`` (the minutes of a
decision step). Upstream multiplies ``beta`` by the step's minutes and charges it per step of
a leg's time, so ``beta`` is $ per vehicle-minute.

The mapping (docs/scenarios/rl4amod.md has the whole table):

* **Demand.** Hour h's rate is ``demand_ratio x`` the sum of the hour's per-minute demand, the
  same hours on every day of the week; zero outside the hours the file covers.
* **Fares and trip times.** Demand-weighted means over the hour. A pair without a trip in a
  covered hour takes its empty time as trip time; hours not covered copy the nearest covered
  hour (ties to the earlier one).
* **Empty times** from ``rebTime``, hours not covered as above; **distances** are the start
  hour's empty times at `SPEED_KMH`.
* **Fleet** ``totalAcc`` at the start hour, split evenly; parking spaces equal the fleet in
  every zone (never binding) and cost nothing. No energy cost: the cost of driving is
  ``beta`` per vehicle-minute (``vehicle_cost_per_min``).
* **Neighbours** (``topology_graph``) are returned with the scenario, for the folder's
  optional ``neighbours.csv``.

Files are read through savmarl's bounded readers: at most `MAX_FILE_BYTES` decompressed,
JSON only (never a pickle). Every problem is one `ScenarioError` naming the file and field.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ScenarioError
from savmarl.scenario.model import (
    HOURS_PER_DAY,
    MAX_AMOUNT,
    MAX_COUNT,
    MAX_ZONES,
    Scenario,
    ValueOfTime,
    max_fleet,
    proportional_placement,
)
from savmarl.scenario.tables import read_text

MAX_FILE_BYTES = 64 * 2**20
"""An RL4AMOD city or parameters file at most, decompressed: 64 MiB (the largest shipped city
is under 4 MiB). Parsed JSON takes some ten times its text in memory."""
SPEED_KMH = 20.0
"""The speed at which distances are derived from empty times: the files carry no distances."""
CELL_KM = 1.0
"""The side of a grid cell in km: zone ``i`` sits at row ``i // nlon``, column ``i % nlon``.
The files carry no coordinates; the centroids serve only to draw the zones."""
DEFAULT_STEP_MINUTES = 3
"""The decision step of a city whose parameters name no ``test_tstep``: upstream's default."""
VALUE_OF_TIME = ValueOfTime("fixed", 15.0, 0.0)
"""Upstream has no waiting cost; savmarl's cost reward needs a value of time, and takes its
default median, the same for every client. The profit reward does not use it."""
MINUTES_PER_DAY = 24 * 60
PARAMETER_KEYS = ("demand_ratio", "json_hr", "beta", "test_tstep")
OPTIONAL_PARAMETER_KEYS = ("test_tstep",)
PARAMETERS_FOLDER = Path(__file__).parent / "builtins" / "data" / "rl4amod"
"""The folder of the shipped ``calibrated_parameters.json`` and its licence."""
LICENCE_NOTICE = (
    "Derived from the RL4AMOD benchmark's city data (github.com/StanfordASL/RL4AMOD), "
    "MIT License, Copyright (c) 2024 gigitresca."
)


@dataclass(frozen=True)
class CityParameters:
    """One city's calibrated parameters, as RL4AMOD names them."""

    demand_ratio: float
    """The factor on the file's per-minute demand."""
    json_hr: int
    """The hour of day the episodes start."""
    beta: float
    """$ per vehicle-minute of driving."""
    test_tstep: int | None = None
    """Minutes of a decision step in upstream's tests; None where it names none."""

    @property
    def step_minutes(self) -> int:
        """The decision step of the source protocol: ``test_tstep``, or 3 where absent."""
        return DEFAULT_STEP_MINUTES if self.test_tstep is None else self.test_tstep


@dataclass(frozen=True, eq=False)
class Rl4amodCity:
    """A scenario read from an RL4AMOD file, with what the scenario itself cannot carry."""

    scenario: Scenario
    neighbours: tuple[tuple[int, int], ...]
    """The ``topology_graph`` edges (zone index pairs, sorted, without repeats)."""
    covered_hours: tuple[int, ...]
    """The hours of day the file's demand covers."""


def shipped_parameters() -> Path:
    """The path of the shipped ``calibrated_parameters.json``."""
    return PARAMETERS_FOLDER / "calibrated_parameters.json"


# ------------------------------------------------------------------------------ reading
def _load_json(path: Path, what: str) -> Any:
    text = read_text(path, what, MAX_FILE_BYTES)

    def refuse(constant: str) -> None:
        raise ScenarioError("file", constant, "JSON numbers (no NaN or Infinity)", source=str(path))

    try:
        return json.loads(text, parse_constant=refuse)
    except json.JSONDecodeError as error:
        raise ScenarioError(
            "file", f"invalid JSON at line {error.lineno} column {error.colno}: {error.msg}",
            f"a JSON {what} file", source=str(path),
        ) from None  # fmt: skip
    except RecursionError:
        raise ScenarioError(
            "file", "values nested too deep", f"a JSON {what} file", source=str(path)
        ) from None


def _is_int(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return True
    return isinstance(value, float) and value.is_integer()


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Fields:
    """Typed reads of a JSON object's fields, each failure one error naming file and field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, value: Any, expected: str, row: int | None = None) -> None:
        raise ScenarioError(field, value, expected, source=self.source, row=row)

    def table(self, value: Any, field: str, row: int | None = None) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            self.fail(field, value, "a JSON object", row)
        return value

    def get(self, table: Mapping[str, Any], key: str, field: str, row: int | None) -> Any:
        if key not in table:
            self.fail(field, None, "this field (it is missing)", row)
        return table[key]

    def integer(
        self, table: Mapping[str, Any], key: str, field: str, low: int, high: int,
        row: int | None = None,
    ) -> int:  # fmt: skip
        value = self.get(table, key, field, row)
        if not _is_int(value) or not low <= value <= high:
            self.fail(field, value, f"an integer in {low}..{high}", row)
        return int(value)

    def number(
        self, table: Mapping[str, Any], key: str, field: str, *, low: float = 0.0,
        above: bool = False, high: float = MAX_AMOUNT, row: int | None = None,
    ) -> float:  # fmt: skip
        value = self.get(table, key, field, row)
        bad = not _is_number(value) or not math.isfinite(value)
        if not bad:
            bad = value <= low if above else value < low
            bad = bad or value > high
        if bad:
            relation = ">" if above else ">="
            self.fail(field, value, f"a number {relation} {low:g} and at most {high:g}", row)
        return float(value)

    def records(self, data: Mapping[str, Any], key: str) -> list[Any]:
        value = self.get(data, key, key, None)
        if not isinstance(value, list):
            self.fail(key, type(value).__name__, "a JSON list of records")
        return value


def read_parameters(path: str | os.PathLike[str] | None = None) -> dict[str, CityParameters]:
    """The calibrated parameters of every city in ``path`` (default: the shipped file)."""
    path = Path(path) if path is not None else shipped_parameters()
    fields = _Fields(str(path))
    data = fields.table(_load_json(path, "RL4AMOD parameters"), "file")
    cities: dict[str, CityParameters] = {}
    for city, entry in data.items():
        entry = fields.table(entry, city)
        unknown = sorted(set(entry) - set(PARAMETER_KEYS))
        if unknown:
            fields.fail(f"{city}.{unknown[0]}", entry[unknown[0]],
                        "no such key: known keys are " + ", ".join(PARAMETER_KEYS))  # fmt: skip
        step = None
        if "test_tstep" in entry:
            step = fields.integer(entry, "test_tstep", f"{city}.test_tstep", 1, 60)
            if 60 % step:
                fields.fail(f"{city}.test_tstep", step, "a number of minutes that divides 60")
        cities[city] = CityParameters(
            demand_ratio=fields.number(entry, "demand_ratio", f"{city}.demand_ratio", above=True),
            json_hr=fields.integer(entry, "json_hr", f"{city}.json_hr", 0, HOURS_PER_DAY - 1),
            beta=fields.number(entry, "beta", f"{city}.beta"),
            test_tstep=step,
        )
    return cities


def city_parameters(city: str, path: str | os.PathLike[str] | None = None) -> CityParameters:
    """One city's calibrated parameters; an unknown city is an error listing the known ones."""
    cities = read_parameters(path)
    if city not in cities:
        source = str(Path(path) if path is not None else shipped_parameters())
        raise ScenarioError(
            "city", city, "one of the file's cities: " + ", ".join(sorted(cities)), source=source
        )
    return cities[city]


@dataclass
class _Raw:
    """A city file's contents, checked, as arrays."""

    n: int
    nlat: int
    nlon: int
    minute: np.ndarray
    origin: np.ndarray
    destination: np.ndarray
    demand: np.ndarray
    trip_min: np.ndarray
    price: np.ndarray
    empty: dict[int, np.ndarray]  # hour of day -> (n, n) empty minutes
    fleet: dict[int, int]  # hour of day -> vehicles
    neighbours: tuple[tuple[int, int], ...]


def _read_city(path: Path) -> _Raw:
    fields = _Fields(str(path))
    data = fields.table(_load_json(path, "RL4AMOD city"), "file")
    nlat = fields.integer(data, "nlat", "nlat", 1, MAX_ZONES)
    nlon = fields.integer(data, "nlon", "nlon", 1, MAX_ZONES)
    n = nlat * nlon
    if n > MAX_ZONES:
        fields.fail("nlat, nlon", f"{nlat} x {nlon} = {n} zones", f"at most {MAX_ZONES} zones")
    last = n - 1

    rows = fields.records(data, "demand")
    columns = np.zeros((6, len(rows)))
    for k, item in enumerate(rows):
        item = fields.table(item, "demand", k)
        columns[:, k] = (
            fields.integer(item, "time_stamp", "demand.time_stamp", 0, MINUTES_PER_DAY - 1, k),
            fields.integer(item, "origin", "demand.origin", 0, last, k),
            fields.integer(item, "destination", "demand.destination", 0, last, k),
            fields.number(item, "demand", "demand.demand", row=k),
            fields.number(item, "travel_time", "demand.travel_time", above=True, row=k),
            fields.number(item, "price", "demand.price", row=k),
        )

    empty: dict[int, np.ndarray] = {}
    for k, item in enumerate(fields.records(data, "rebTime")):
        item = fields.table(item, "rebTime", k)
        hour = fields.integer(item, "time_stamp", "rebTime.time_stamp", 0, HOURS_PER_DAY - 1, k)
        o = fields.integer(item, "origin", "rebTime.origin", 0, last, k)
        d = fields.integer(item, "destination", "rebTime.destination", 0, last, k)
        minutes = fields.number(item, "reb_time", "rebTime.reb_time", above=True, row=k)
        table = empty.setdefault(hour, np.full((n, n), np.nan))
        if not np.isnan(table[o, d]):
            fields.fail("rebTime", f"hour {hour} from {o} to {d} twice",
                        "one record per hour and zone pair", k)  # fmt: skip
        table[o, d] = minutes
    if not empty:
        fields.fail("rebTime", "no records", "empty-leg times for at least one hour")
    for hour, table in sorted(empty.items()):
        missing = np.argwhere(np.isnan(table))
        if len(missing):
            o, d = (int(i) for i in missing[0])
            expected = "a time for every zone pair (the diagonal included) in each hour given"
            fields.fail("rebTime", f"no record for hour {hour} from {o} to {d}", expected)

    fleet: dict[int, int] = {}
    for k, item in enumerate(fields.records(data, "totalAcc")):
        item = fields.table(item, "totalAcc", k)
        hour = fields.integer(item, "hour", "totalAcc.hour", 0, HOURS_PER_DAY - 1, k)
        if hour in fleet:
            fields.fail("totalAcc.hour", hour, "one record per hour", k)
        fleet[hour] = fields.integer(item, "acc", "totalAcc.acc", 1, min(MAX_COUNT, max_fleet()), k)

    neighbours: set[tuple[int, int]] = set()
    for k, item in enumerate(fields.records(data, "topology_graph")):
        item = fields.table(item, "topology_graph", k)
        i = fields.integer(item, "i", "topology_graph.i", 0, last, k)
        j = fields.integer(item, "j", "topology_graph.j", 0, last, k)
        neighbours.add((i, j))

    minute, origin, destination, demand, trip_min, price = columns
    return _Raw(
        n, nlat, nlon, minute.astype(np.int64), origin.astype(np.int64),
        destination.astype(np.int64), demand, trip_min, price, empty, fleet,
        tuple(sorted(neighbours)),
    )  # fmt: skip


# ------------------------------------------------------------------------------ mapping
def nearest_hours(covered: list[int] | tuple[int, ...]) -> np.ndarray:
    """(24,) for each hour of day the nearest covered hour on the 24-hour clock (itself where
    covered; ties to the earlier covered hour)."""
    if not covered:
        raise ValueError("no covered hour")
    hours = np.arange(HOURS_PER_DAY)
    best = np.empty(HOURS_PER_DAY, np.int64)
    for h in hours:
        # distance back to each covered hour first, so a tie goes to the earlier one
        keys = [(min((h - c) % 24, (c - h) % 24), (h - c) % 24 > 12, c) for c in covered]
        best[h] = min(keys)[2]
    return best


def _hourly_means(raw: _Raw, ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """(24, n, n) hourly rate, fare and trip time sums, and the covered hours."""
    n = raw.n
    hour = raw.minute // 60
    weight = raw.demand * ratio
    shape = (HOURS_PER_DAY, n, n)
    index = (hour, raw.origin, raw.destination)
    rate = np.zeros(shape)
    np.add.at(rate, index, weight)
    fare_sum, time_sum, count = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    plain_fare, plain_time = np.zeros(shape), np.zeros(shape)
    np.add.at(fare_sum, index, weight * raw.price)
    np.add.at(time_sum, index, weight * raw.trip_min)
    np.add.at(count, index, 1.0)
    np.add.at(plain_fare, index, raw.price)
    np.add.at(plain_time, index, raw.trip_min)
    with np.errstate(invalid="ignore", divide="ignore"):
        # demand-weighted; a pair whose records all have zero demand: their plain mean
        fare = np.where(rate > 0, fare_sum / rate, plain_fare / count)
        trip = np.where(rate > 0, time_sum / rate, plain_time / count)
    covered = sorted(int(h) for h in np.unique(hour))
    return rate, fare, trip, covered


def _convert(raw: _Raw, params: CityParameters, name: str, source: str) -> Rl4amodCity:
    """The scenario of a checked city file under ``params``."""
    n = raw.n
    start = params.json_hr
    if start not in raw.fleet:
        raise ScenarioError(
            "totalAcc", f"no record for the start hour {start} (json_hr)",
            f"a fleet for hour {start}; the file has hours {sorted(raw.fleet)}", source=source,
        )  # fmt: skip
    fleet = raw.fleet[start]
    rate, fare, trip, covered = _hourly_means(raw, params.demand_ratio)

    reb_hours = sorted(raw.empty)
    empty = np.stack([raw.empty[int(c)] for c in nearest_hours(reb_hours)])
    if covered:
        has_trip = ~np.isnan(trip)
        trip = np.where(has_trip, trip, empty)  # a pair without trips: its empty time
        trip = trip[nearest_hours(covered)]
    else:
        trip = empty.copy()
    fare = np.nan_to_num(fare, nan=0.0)
    fares = np.zeros((HOURS_PER_DAY, n, n))
    fares[covered] = fare[covered]  # no fare where there is no demand
    demand_day = np.zeros((HOURS_PER_DAY, n, n))
    demand_day[covered] = rate[covered]
    demand = np.tile(demand_day, (7, 1, 1))
    distance = empty[start] * SPEED_KMH / 60.0

    grid = np.arange(n)
    centroids = np.stack([(grid % raw.nlon + 0.5) * CELL_KM, (grid // raw.nlon + 0.5) * CELL_KM], 1)
    spaces = np.full(n, fleet, np.int64)
    initial = proportional_placement(fleet, np.ones(n), spaces)
    hours = ", ".join(f"{h:02d}:00" for h in covered) or "none"
    description = (
        f"RL4AMOD's {name} ({raw.nlat} x {raw.nlon} zones), demand x {params.demand_ratio:g} "
        f"in the hours starting {hours} every day, episodes from {start:02d}:00, "
        f"{params.step_minutes}-minute steps, ${params.beta:g} per vehicle-minute. "
        f"Distances are empty times at {SPEED_KMH:g} km/h; parking is never binding and free. "
        f"See docs/scenarios/rl4amod.md. {LICENCE_NOTICE}"
    )
    try:
        scenario = Scenario(
            name=name,
            zone_ids=tuple(range(n)),
            zone_names=tuple(f"zone {i}" for i in range(n)),
            centroids_km=centroids,
            travel_time_min=trip,
            distance_km=distance,
            demand_per_hour=demand,
            parking_spaces=spaces,
            parking_fee_per_hour=np.zeros(n),
            fleet_size=fleet,
            initial_vehicles=initial,
            value_of_time=VALUE_OF_TIME,
            energy_cost_per_km=0.0,
            max_wait_min=float(params.step_minutes),
            description=description,
            fare_per_trip=fares,
            empty_travel_time_min=empty,
            vehicle_cost_per_min=params.beta,
            start_hour=start,
            reference_step_minutes=params.step_minutes,
        )
    except ScenarioError as error:
        raise ScenarioError(
            error.field, error.value, error.expected, source=source, row=error.row
        ) from None
    return Rl4amodCity(scenario, raw.neighbours, tuple(covered))


def import_rl4amod(
    path: str | os.PathLike[str],
    city: str,
    *,
    params: str | os.PathLike[str] | None = None,
    name: str | None = None,
) -> Rl4amodCity:
    """Read the RL4AMOD city file at ``path`` (JSON, or gzipped JSON) under ``city``'s
    calibrated parameters (from ``params``, default the shipped file) as a scenario named
    ``name`` (default ``city``)."""
    parameters = city_parameters(city, params)
    path = Path(path)
    raw = _read_city(path)
    return _convert(raw, parameters, name or city, str(path))


def import_rl4amod_to_folder(
    path: str | os.PathLike[str],
    city: str,
    out: str | os.PathLike[str],
    *,
    params: str | os.PathLike[str] | None = None,
    name: str | None = None,
    arrays: str = "npz",
    extra_files: Mapping[str, str] | None = None,
) -> Rl4amodCity:
    """`import_rl4amod`, written as a scenario folder at ``out`` (with ``neighbours.csv``)."""
    from savmarl.scenario.folder import save_scenario

    imported = import_rl4amod(path, city, params=params, name=name)
    save_scenario(
        imported.scenario, out, arrays=arrays, neighbours=imported.neighbours,
        extra_files=extra_files, keep=[p for p in (path, params) if p is not None],
    )  # fmt: skip
    return imported
