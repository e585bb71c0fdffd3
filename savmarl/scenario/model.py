"""The `Scenario`: everything a simulation run needs, frozen and validated on construction.

Conventions used throughout savmarl:

* Zones are indexed ``0 .. n-1`` in the order of ``zone_ids``; ``zone_ids`` keep the source's
  own identifiers (for example TLC LocationIDs).
* Time is in minutes, distance in km, money in dollars.
* Hour of week ``0`` is Monday 00:00-01:00 and ``167`` is Sunday 23:00-24:00.
* ``travel_time_min[h, i, j]`` is the time from zone ``i`` to zone ``j`` for a leg that starts
  in hour of day ``h``; the diagonal is the time of a trip inside a zone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from savmarl.errors import ScenarioError
from savmarl.validation import check_integer, is_integer, is_number, memory_budget

HOURS_PER_DAY = 24
HOURS_PER_WEEK = 168
DAY_NAMES = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
MAX_COUNT = 10**9  # vehicles and spaces; far beyond any city, well inside int64
MAX_ZONES = 500
"""The most zones a scenario may have. Its demand array alone is 168 x n x n floats (336 MB at
500 zones), and the simulator keeps more of that size, so a file declaring more zones is
refused before anything that size is allocated (docs/reliability.md)."""
MAX_AMOUNT = 1e6
"""The largest distance (km), time (minutes), price ($) or coordinate a scenario may hold, the
importer's caps. The value of time is not capped here (a run whose costs it makes infinite is
refused by the simulator and by training, naming the step)."""
MAX_SIGMA = 10.0
"""The largest log-space spread of a lognormal value of time (as ``--vot-sigma``)."""
BYTES_PER_VEHICLE = 512
"""What the simulator keeps per vehicle, with room for its events: the fleet limit is the
memory budget over this (`max_fleet`)."""


def max_fleet() -> int:
    """The largest fleet a scenario may have: the memory budget over `BYTES_PER_VEHICLE` (7.8
    million vehicles at the default 4 GB), and never above `MAX_COUNT`."""
    return min(MAX_COUNT, memory_budget() // BYTES_PER_VEHICLE)


MAX_TRIPS_PER_HOUR = 1e6
"""The most trip requests per hour a scenario may expect, for one zone pair and for the whole
city: about 20 times New York's taxi peak, far below what overflows a Poisson draw."""


@dataclass(frozen=True)
class ValueOfTime:
    """Clients' value of time in $/h, drawn once per client from the demand stream.

    ``distribution`` is ``"lognormal"`` (median ``median``, log-space standard deviation
    ``sigma``) or ``"fixed"`` (every client values time at ``median``; ``sigma`` must be 0).
    """

    distribution: str = "lognormal"
    median: float = 15.0
    sigma: float = 0.5

    def __post_init__(self) -> None:
        if self.distribution not in ("lognormal", "fixed"):
            raise ScenarioError(
                "value_of_time.distribution", self.distribution, "'lognormal' or 'fixed'"
            )
        _check_scalar("value_of_time.median", self.median, positive=True)
        _check_scalar("value_of_time.sigma", self.sigma, high=MAX_SIGMA)
        if self.distribution == "fixed" and self.sigma != 0:
            raise ScenarioError("value_of_time.sigma", self.sigma, "0 for a fixed value of time")

    @property
    def mean(self) -> float:
        """The distribution's mean in $/h."""
        return self.median * math.exp(0.5 * self.sigma**2)

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Draw ``size`` values of time in $/h."""
        if self.distribution == "fixed":
            return np.full(size, float(self.median))
        return rng.lognormal(math.log(self.median), self.sigma, size)


def first_true(mask: np.ndarray) -> tuple[int, ...] | None:
    """The index of the first True entry of ``mask`` (None if there is none).

    Unlike ``np.argwhere(mask)[0]`` it allocates nothing the size of the array.
    """
    flat = mask.ravel()
    k = int(flat.argmax())
    if not flat[k]:
        return None
    return tuple(int(i) for i in np.unravel_index(k, mask.shape))


def _check_scalar(
    name: str, value: Any, *, positive: bool = False, high: float = math.inf
) -> float:
    if not is_number(value):
        raise ScenarioError(name, value, "a number")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(name, value, "a finite number")
    if value > high:  # a finite value this large would make the costs overflow to infinity
        raise ScenarioError(name, value, f"a number at most {high:g}")
    if positive and value <= 0:
        raise ScenarioError(name, value, "a number > 0")
    if value < 0:
        raise ScenarioError(name, value, "a number >= 0")
    return value


def _check_array(
    name: str,
    value: Any,
    shape: tuple[int, ...],
    *,
    integer: bool = False,
    positive: bool = False,
    any_sign: bool = False,
    high: float = math.inf,
) -> np.ndarray:
    """Convert ``value`` to a read-only array of ``shape`` and check its entries (each at most
    ``high`` in size)."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(name, value, f"a numeric array of shape {shape}") from None
    if array.shape != shape:
        raise ScenarioError(name, f"array of shape {array.shape}", f"shape {shape}")
    finite = np.isfinite(array)
    if not finite.all():  # one mask the size of the array, not two: a city's demand is large
        index = first_true(~finite)
        raise ScenarioError(name, float(array[index]), "finite numbers", row=_row(index))
    del finite
    if not math.isinf(high):
        over = np.abs(array) > high
        if over.any():
            index = first_true(over)
            raise ScenarioError(name, float(array[index]), f"numbers at most {high:g}",
                                row=_row(index))  # fmt: skip
        del over
    bad = array <= 0 if positive else array < 0
    if not any_sign and bad.any():
        index = first_true(bad)
        expected = "numbers > 0" if positive else "numbers >= 0"
        raise ScenarioError(name, float(array[index]), expected, row=_row(index))
    if integer:
        bad = (array != np.round(array)) | (np.abs(array) > MAX_COUNT)
        if bad.any():
            index = first_true(bad)
            expected = f"whole numbers up to {MAX_COUNT:.0e}"
            raise ScenarioError(name, float(array[index]), expected, row=_row(index))
        array = array.astype(np.int64)
    array.setflags(write=False)
    return array


def _check_demand_bounds(demand: np.ndarray) -> None:
    """Each rate and each hour's total at most `MAX_TRIPS_PER_HOUR`."""
    over = demand > MAX_TRIPS_PER_HOUR
    if over.any():
        index = first_true(over)
        raise ScenarioError(
            "demand_per_hour", float(demand[index]),
            f"at most {MAX_TRIPS_PER_HOUR:.0e} trips per hour", row=index,
        )  # fmt: skip
    totals = demand.sum(axis=(1, 2))
    if totals.max() > MAX_TRIPS_PER_HOUR:
        hour = int(totals.argmax())
        raise ScenarioError(
            "demand_per_hour",
            f"{float(totals[hour]):.6g} trips in hour of week {hour}",
            f"at most {MAX_TRIPS_PER_HOUR:.0e} trips per hour in the whole city",
        )


def _row(index: tuple[int, ...]) -> int | tuple[int, ...]:
    return index[0] if len(index) == 1 else index


@dataclass(frozen=True, eq=False)
class Scenario:
    """A city, its demand, its fleet and its costs. Frozen; validated on construction.

    Every array is copied and made read-only. An invalid field raises `ScenarioError`
    naming the field, the offending value and what was expected.
    """

    name: str
    """Short identifier, e.g. ``"atlanta21"``."""
    zone_ids: tuple[int, ...]
    """The source's zone identifiers, unique non-negative integers."""
    zone_names: tuple[str, ...]
    """Human-readable zone names."""
    centroids_km: np.ndarray
    """(n, 2) zone centroids, x and y in km."""
    travel_time_min: np.ndarray
    """(24, n, n) travel time in minutes by hour of day the leg starts; all > 0."""
    distance_km: np.ndarray
    """(n, n) road distance in km; the diagonal is the mean trip length inside a zone; all > 0."""
    demand_per_hour: np.ndarray
    """(168, n, n) Poisson rate of trip requests per hour, by hour of week, origin, destination."""
    parking_spaces: np.ndarray
    """(n,) parking spaces available to the fleet in each zone."""
    parking_fee_per_hour: np.ndarray
    """(n,) parking fee in $ per vehicle-hour, charged pro rata."""
    fleet_size: int
    """Number of SAVs."""
    initial_vehicles: np.ndarray
    """(n,) vehicles parked in each zone at the start; sums to ``fleet_size``."""
    value_of_time: ValueOfTime = field(default_factory=ValueOfTime)
    """Clients' value of time in $/h."""
    energy_cost_per_km: float = 0.09
    """Gas or energy cost in $ per km driven."""
    max_wait_min: float = 1440.0
    """Patience: a client still unassigned after this many minutes gives up."""
    max_pickup_min: float = math.inf
    """Pick-up radius: a client is assigned only to a vehicle that reaches them within this many
    minutes; the others wait in their zone's queue. ``inf`` (the default, and the reading of a
    scenario file without the field) is any distance."""
    description: str = ""
    """Free text: where the scenario comes from and what it assumes."""
    version: str = ""
    """The calibration's version, such as ``"2"``: a built-in scenario whose numbers change
    gets a new version, named in its docs and by ``savmarl scenario show``."""
    fare_per_trip: np.ndarray | None = None
    """(24, n, n) fare in $ of a trip by hour of day of its pick-up, origin and destination;
    None (the default): the scenario has no fares and its runs are judged on cost alone."""
    empty_travel_time_min: np.ndarray | None = None
    """(24, n, n) minutes of an empty leg (pick-up, relocation, parking search) by hour of day
    the leg starts; None (the default): empty legs take ``travel_time_min``."""
    vehicle_cost_per_min: float = 0.0
    """$ per minute a vehicle drives, occupied or empty (RL4AMOD's beta); weighed by the profit
    reward and KPI only."""
    start_hour: int = 0
    """Hour of week at which the scenario's episodes start by default (0 is Monday 00:00)."""
    reference_step_minutes: int = 60
    """The decision step, in minutes, of the protocol the scenario comes from (RL4AMOD's test
    step); a whole number of minutes dividing 60."""

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if not isinstance(self.name, str) or not self.name.strip():
            raise ScenarioError("name", self.name, "a non-empty string")
        try:
            zone_ids = tuple(self.zone_ids)
        except TypeError:
            raise ScenarioError("zone_ids", self.zone_ids, "a sequence of integers") from None
        n = len(zone_ids)
        if n < 1:
            raise ScenarioError("zone_ids", zone_ids, "at least one zone")
        if n > MAX_ZONES:
            raise ScenarioError("zone_ids", f"{n} zones", f"at most {MAX_ZONES} zones")
        for i, zone_id in enumerate(zone_ids):
            if not is_integer(zone_id):
                raise ScenarioError("zone_ids", zone_id, "an integer", row=i)
            if zone_id < 0:
                raise ScenarioError("zone_ids", int(zone_id), "an integer >= 0", row=i)
        zone_ids = tuple(int(z) for z in zone_ids)
        if len(set(zone_ids)) != n:
            duplicate = next(z for z in zone_ids if zone_ids.count(z) > 1)
            raise ScenarioError("zone_ids", duplicate, "unique zone ids")
        set_("zone_ids", zone_ids)

        try:
            names = tuple(self.zone_names) if not isinstance(self.zone_names, str) else None
        except TypeError:
            names = None
        if names is None or len(names) != n:
            raise ScenarioError("zone_names", self.zone_names, f"{n} names, one per zone")
        for i, zone_name in enumerate(names):
            if not isinstance(zone_name, str) or not zone_name.strip():
                raise ScenarioError("zone_names", zone_name, "a non-empty string", row=i)
        set_("zone_names", names)

        centroids = _check_array(
            "centroids_km", self.centroids_km, (n, 2), any_sign=True, high=MAX_AMOUNT
        )
        set_("centroids_km", centroids)
        set_(
            "travel_time_min",
            _check_array(
                "travel_time_min",
                self.travel_time_min,
                (HOURS_PER_DAY, n, n),
                positive=True,
                high=MAX_AMOUNT,
            ),
        )
        distances = _check_array(
            "distance_km", self.distance_km, (n, n), positive=True, high=MAX_AMOUNT
        )
        set_("distance_km", distances)
        demand = _check_array("demand_per_hour", self.demand_per_hour, (HOURS_PER_WEEK, n, n))
        _check_demand_bounds(demand)
        set_("demand_per_hour", demand)
        set_(
            "parking_spaces",
            _check_array("parking_spaces", self.parking_spaces, (n,), integer=True),
        )
        set_(
            "parking_fee_per_hour",
            _check_array("parking_fee_per_hour", self.parking_fee_per_hour, (n,), high=MAX_AMOUNT),
        )
        if isinstance(self.fleet_size, bool) or not isinstance(self.fleet_size, (int, np.integer)):
            raise ScenarioError("fleet_size", self.fleet_size, "an integer")
        if self.fleet_size < 1:
            raise ScenarioError("fleet_size", self.fleet_size, "an integer >= 1")
        if self.fleet_size > max_fleet():
            raise ScenarioError(
                "fleet_size", self.fleet_size, f"at most {max_fleet()} vehicles (the memory "
                f"budget over {BYTES_PER_VEHICLE} bytes a vehicle; SAVMARL_MEMORY_BUDGET)",
            )  # fmt: skip
        set_("fleet_size", int(self.fleet_size))
        initial = _check_array("initial_vehicles", self.initial_vehicles, (n,), integer=True)
        set_("initial_vehicles", initial)
        if int(initial.sum()) != self.fleet_size:
            raise ScenarioError(
                "initial_vehicles",
                f"placement summing to {int(initial.sum())}",
                f"a placement summing to fleet_size = {self.fleet_size}",
            )
        over = np.flatnonzero(initial > self.parking_spaces)
        if over.size:
            z = int(over[0])
            raise ScenarioError(
                "initial_vehicles",
                int(initial[z]),
                f"at most parking_spaces = {int(self.parking_spaces[z])} (vehicles start parked)",
                row=z,
            )
        # with every zone's start within its spaces, the spaces add up to at least the fleet,
        # so an idle vehicle always finds a space somewhere
        if not isinstance(self.value_of_time, ValueOfTime):
            raise ScenarioError("value_of_time", self.value_of_time, "a ValueOfTime")
        set_(
            "energy_cost_per_km",
            _check_scalar("energy_cost_per_km", self.energy_cost_per_km, high=MAX_AMOUNT),
        )
        set_(
            "max_wait_min",
            _check_scalar("max_wait_min", self.max_wait_min, positive=True, high=MAX_AMOUNT),
        )
        radius = self.max_pickup_min
        if not is_number(radius) or math.isnan(radius) or radius <= 0:
            raise ScenarioError("max_pickup_min", radius, "a number of minutes > 0, or inf")
        set_("max_pickup_min", float(radius))
        if not isinstance(self.description, str):
            raise ScenarioError("description", self.description, "a string")
        if not isinstance(self.version, str) or len(self.version) > 40:
            raise ScenarioError("version", self.version, "a string of at most 40 characters")
        for name in ("fare_per_trip", "empty_travel_time_min"):
            if getattr(self, name) is not None:
                positive = name == "empty_travel_time_min"
                table = _check_array(
                    name, getattr(self, name), (HOURS_PER_DAY, n, n), positive=positive,
                    high=MAX_AMOUNT,
                )  # fmt: skip
                set_(name, table)
        set_(
            "vehicle_cost_per_min",
            _check_scalar("vehicle_cost_per_min", self.vehicle_cost_per_min, high=MAX_AMOUNT),
        )
        hours = f"an integer hour of week in 0..{HOURS_PER_WEEK - 1}"
        if not is_integer(self.start_hour) or not 0 <= self.start_hour < HOURS_PER_WEEK:
            raise ScenarioError("start_hour", self.start_hour, hours)
        set_("start_hour", int(self.start_hour))
        step = self.reference_step_minutes
        if not is_integer(step) or not 1 <= step <= 60 or 60 % step:
            raise ScenarioError(
                "reference_step_minutes", step, "a whole number of minutes that divides 60"
            )
        set_("reference_step_minutes", int(step))

    # ------------------------------------------------------------------ derived facts
    @property
    def n_zones(self) -> int:
        """Number of zones."""
        return len(self.zone_ids)

    def trips_per_day(self) -> np.ndarray:
        """Expected requests on each day of the week, Monday first (7,)."""
        return self.demand_per_hour.reshape(7, HOURS_PER_DAY, -1).sum(axis=(1, 2))

    def trips_per_hour_of_week(self) -> np.ndarray:
        """Expected requests in each hour of the week (168,)."""
        return self.demand_per_hour.sum(axis=(1, 2))

    def mean_trip_time_min(self) -> float:
        """Demand-weighted mean in-vehicle trip time in minutes."""
        hour_of_day = np.arange(HOURS_PER_WEEK) % HOURS_PER_DAY
        weights = self.demand_per_hour
        total = weights.sum()
        if total == 0:
            return 0.0
        return float((weights * self.travel_time_min[hour_of_day]).sum() / total)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def with_fleet(self, fleet_size: int) -> Scenario:
        """A copy with another fleet, placed in proportion to parking spaces."""
        if not is_integer(fleet_size):
            raise ScenarioError("fleet_size", fleet_size, "an integer")
        spaces = self.parking_spaces
        if not 1 <= fleet_size <= int(spaces.sum()):
            raise ScenarioError(
                "fleet_size", fleet_size, f"an integer in 1..{int(spaces.sum())} (total spaces)"
            )
        placement = proportional_placement(int(fleet_size), spaces, spaces)
        return self.replace(fleet_size=int(fleet_size), initial_vehicles=placement)

    def content_digest(self) -> str:
        """A SHA-256 hex digest of what the simulator sees: every field but the ``description``
        and the ``version``, which label the content rather than make it.

        Arrays are hashed in a canonical form (little-endian float64 or int64 with their
        shape), so equal scenarios have equal digests whichever file form they came from. Run
        ids and checkpoints record it: a scenario edited on disk is a different scenario.
        """
        cached = self.__dict__.get("_digest")
        if cached is not None:
            return cached
        digest = hashlib.sha256(b"savmarl.scenario.content/1")
        for f in dataclasses.fields(self):
            if f.name in ("description", "version"):
                continue
            value = getattr(self, f.name)
            if f.name in _ADDED_FIELDS and _is_default(value, f.default):
                continue  # a scenario that does not use a later field keeps its digest
            if isinstance(value, np.ndarray):
                kind = "<i8" if value.dtype.kind in "iu" else "<f8"
                canonical = np.ascontiguousarray(value, dtype=kind)
                head = {"field": f.name, "dtype": kind, "shape": list(canonical.shape)}
                digest.update(json.dumps(head, sort_keys=True).encode())
                digest.update(canonical.tobytes())
                continue
            if isinstance(value, ValueOfTime):
                value = [value.distribution, float(value.median), float(value.sigma)]
            elif isinstance(value, float):
                value = repr(value)  # exact, unlike JSON's shortest form across versions
            digest.update(json.dumps({"field": f.name, "value": value}).encode())
        text = digest.hexdigest()
        object.__setattr__(self, "_digest", text)
        return text

    # ------------------------------------------------------------------ equality
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not (
                    isinstance(a, np.ndarray)
                    and isinstance(b, np.ndarray)
                    and a.shape == b.shape
                    and np.array_equal(a, b)
                ):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Scenario(name={self.name!r}, zones={self.n_zones}, fleet={self.fleet_size}, "
            f"trips/day={self.trips_per_day().mean():.0f})"
        )


_ADDED_FIELDS = frozenset(
    {"fare_per_trip", "empty_travel_time_min", "vehicle_cost_per_min", "start_hour",
     "reference_step_minutes"}
)  # fmt: skip
"""Fields added after digests were first recorded: hashed only when not at their default."""


def _is_default(value: Any, default: Any) -> bool:
    return value is None if default is None else value == default


def proportional_placement(total: int, weights: np.ndarray, capacity: np.ndarray) -> np.ndarray:
    """Split ``total`` vehicles over zones in proportion to ``weights``, at most ``capacity`` each.

    Zones that would exceed their capacity are filled and the rest is shared among the others
    again; largest-remainder rounding (ties to the lower zone index) keeps the sum exact.
    """
    weights = np.asarray(weights, dtype=np.float64)
    capacity = np.asarray(capacity, dtype=np.int64)
    check_integer("fleet_size", total, 0, error=ScenarioError)
    if weights.shape != capacity.shape or not np.all(np.isfinite(weights) & (weights >= 0)):
        raise ScenarioError("weights", weights, f"{len(capacity)} finite numbers >= 0")
    if total > capacity.sum():
        raise ScenarioError("fleet_size", total, f"at most {int(capacity.sum())} (total spaces)")
    placement = np.zeros(len(weights), np.int64)
    open_ = capacity > 0
    while True:
        left = total - int(placement.sum())
        if left == 0:
            ideal = placement.astype(np.float64)
            break
        share = np.where(open_, weights, 0.0)
        if share.sum() == 0:
            share = open_.astype(np.float64)  # no weight left: spread evenly
        ideal = placement + left * share / share.sum()
        full = open_ & (ideal >= capacity)
        if not full.any():
            break
        placement[full] = capacity[full]
        open_ &= ~full
    whole = np.floor(ideal).astype(np.int64)
    order = np.argsort(-(ideal - whole), kind="stable")
    for z in order[: total - int(whole.sum())]:
        whole[z] += 1
    return whole
