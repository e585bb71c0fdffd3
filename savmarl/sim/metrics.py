"""Every KPI, declared once, and the three rewards.

Accounting rule: each cost is booked in the hour in which it is incurred. The kernel books a
vehicle's activity and a client's wait up to each event and up to each hour's end, so an
interval that spans an hour boundary is split between the hours pro rata. Hour ``h`` covers
simulated minutes ``[60 h, 60 h + 60)``; an event exactly at ``60 h + 60`` belongs to hour
``h + 1``.

For hour ``h``:

* ``W`` is the set of clients who spent some time waiting (requested, not yet picked up or given
  up) during the hour, and ``wait_i`` the part of client ``i``'s wait that fell inside the hour,
  in hours. ``wait_cost = sum over W of vot_i * wait_i``.
* ``ET`` is the set of vehicles that drove some distance without a client during the hour
  (relocating, cruising for parking or driving to a pick-up), and ``empty_km_j`` the km vehicle
  ``j`` drove empty inside the hour, pro rata of its leg's time.
  ``empty_cost = gas * sum over ET of empty_km_j``.
* ``P`` is the set of vehicles parked at some time during the hour, and ``parking_cost`` the sum
  of ``fee_z * parked_hours`` over the zones they were parked in.

The study's reward is
``R = -(wait_cost / |W| + empty_cost / |ET| + parking_cost / |P|)``, an empty set contributing 0.
The ``total_cost`` reward is ``-(wait_cost + empty_cost + parking_cost)``, what an operator pays,
and the ``cost_per_vehicle`` reward is that divided by the fleet size (`hour_reward`).

Every KPI is declared once, as a `Kpi` in `KPIS`: its type, unit and meaning, how an hour's
value comes from the kernel's output vector, how a run aggregates its hours, and which records
carry it. `HourMetrics`, `hour_metrics`, `EpisodeSummary` and `summarize` are built from
`KPIS`, and so are the training records (`savmarl.policies.records`), their CSVs and what
``savmarl simulate`` prints. Adding a KPI takes three edits: its slot below (and ``N_SLOTS``),
its booking in `savmarl.sim.kernel`, and its `Kpi`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from savmarl.errors import SavmarlError
from savmarl.vocabulary import REWARDS

# Slots of the kernel's per-hour output vector (plain ints: the numba kernel indexes with them).
REQUESTS = 0
SERVED = 1
ABANDONED = 2
WAITING_AT_END = 3
QUEUED_AT_END = 4
WAIT_SUM_MIN = 5  # full waits of clients picked up in the hour
WAIT_P95_MIN = 6
EMPTY_KM = 7
OCCUPIED_KM = 8
PARKED_VEHICLE_HOURS = 9
PARKING_COST = 10
IN_SERVICE_VEHICLE_HOURS = 11
WAIT_COST = 12
N_WAITING_CLIENTS = 13
N_EMPTY_VEHICLES = 14
N_PARKED_VEHICLES = 15
RELOCATIONS = 16
CRUISES = 17
REVENUE = 18
VEHICLE_TIME_COST = 19
EMPTY_VEHICLE_HOURS = 20
STEP_HOURS = 21  # the step's length in hours: 1 at the default hourly steps
N_SLOTS = 22

# How a run aggregates the hourly values of a KPI (`Kpi.run`).
SUM = "sum"
"""The sum over the run's hours."""
SERVED_MEAN = "served_mean"
"""The mean over the run's hours weighted by each hour's ``served`` (0 if none was served)."""
MEAN = "mean"
"""The plain mean over the run's hours."""
LAST = "last"
"""The last hour's value."""
AGGREGATES = (SUM, SERVED_MEAN, MEAN, LAST)

WEEK, EVAL, REPORT = "week", "eval", "report"
RECORDS = (WEEK, EVAL, REPORT)
"""What may carry a KPI (`Kpi.records`): ``"week"`` the training week record (``weeks.csv``),
``"eval"`` the evaluation record (``evaluation.csv``), ``"report"`` the experiment report's KPI
tables."""

HourFormula = Callable[[np.ndarray, int, float], float]
"""An hour's value from the kernel's output vector, the fleet size and the energy cost per km."""
RunFormula = Callable[[Sequence[Any], Mapping[str, Any], int], float]
"""A run's value from its `HourMetrics`, the run values of the KPIs declared before it
(by `Kpi.summary_name`) and the fleet size."""


@dataclass(frozen=True)
class Kpi:
    """One KPI: what it means, where its hourly value comes from and how a run aggregates it.

    An hour's value comes from exactly one of ``slot`` (the kernel's output ``out[slot]``),
    ``derive`` (a formula on the output vector) or ``of_hour`` (a formula on the hour's other
    KPIs, a property of `HourMetrics` rather than a field); a KPI with none of them exists
    only for whole runs, and its ``run`` is then a `RunFormula`.
    """

    name: str
    """The attribute's name in `HourMetrics` (and in `EpisodeSummary` but for ``run_name``)."""
    type: type
    """``int`` or ``float``."""
    unit: str
    """``"$"``, ``"km"``, ``"min"``, ``"clients"``, ``"share"``... (what one unit is)."""
    doc: str
    """One line: what the KPI measures."""
    slot: int | None = None
    """The slot of the kernel's output vector that holds the hour's value."""
    derive: HourFormula | None = None
    """The hour's value as a formula on the output vector (`per_served`, `per_vehicle_hour`...)."""
    of_hour: Callable[[Any], float] | None = None
    """The hour's value as a formula on its `HourMetrics` (a property, not a field)."""
    run: str | RunFormula | None = SUM
    """How a run aggregates it: one of `AGGREGATES`, a `RunFormula`, or None (hourly only)."""
    run_name: str | None = None
    """Its name in `EpisodeSummary` and the records where that differs from ``name``."""
    records: frozenset[str] = frozenset()
    """Which of `RECORDS` carry its run value."""
    default: int | float | None = None
    """A record stored before the KPI existed reads as this (None: NaN for a float; an int KPI
    added to a record later must declare one)."""
    shown: tuple[str, str] | None = None
    """``(label, template)``: the row ``savmarl simulate`` prints for it, the template a
    `str.format` one over the run's values (None: not printed)."""

    def __post_init__(self) -> None:
        if self.type not in (int, float):
            raise ValueError(f"KPI {self.name}: type {self.type!r}, expected int or float")
        sources = [s for s in (self.slot, self.derive, self.of_hour) if s is not None]
        if len(sources) > 1:
            raise ValueError(f"KPI {self.name}: give one of slot, derive and of_hour")
        if not sources and not callable(self.run):
            raise ValueError(f"KPI {self.name}: no hourly value, so its run needs a formula")
        if self.run is not None and not callable(self.run) and self.run not in AGGREGATES:
            raise ValueError(f"KPI {self.name}: run {self.run!r}, expected one of {AGGREGATES}")
        if not set(self.records) <= set(RECORDS):
            raise ValueError(f"KPI {self.name}: records {sorted(self.records)}, from {RECORDS}")
        if self.records and self.run is None:
            raise ValueError(f"KPI {self.name}: records carry run values; it has no run value")

    @property
    def summary_name(self) -> str:
        """Its name in `EpisodeSummary` and in the records."""
        return self.run_name or self.name

    @property
    def hourly(self) -> str | None:
        """``"field"`` (a field of `HourMetrics`), ``"property"`` (computed from the fields) or
        None (run only)."""
        if self.of_hour is not None:
            return "property"
        return "field" if self.slot is not None or self.derive is not None else None

    def record_default(self) -> int | float | None:
        """The value a record stored without this KPI reads as (None: such a record is
        refused)."""
        if self.default is not None:
            return self.default
        return math.nan if self.type is float else None


def per_served(slot: int) -> HourFormula:
    """``out[slot]`` per client served in the hour (0 if none)."""
    return lambda out, fleet_size, energy_cost_per_km: (
        out[slot] / out[SERVED] if out[SERVED] else 0.0
    )


def per_vehicle_hour(slot: int) -> HourFormula:
    """``out[slot]`` per vehicle of the fleet and hour of the step (a share of the fleet's
    time, for a slot of vehicle-hours)."""
    return lambda out, fleet_size, energy_cost_per_km: out[slot] / (fleet_size * out[STEP_HOURS])


def energy_cost(slot: int) -> HourFormula:
    """``out[slot]`` km times the scenario's energy cost per km."""
    return lambda out, fleet_size, energy_cost_per_km: out[slot] * energy_cost_per_km


def ratio(numerator: str, *parts: str) -> RunFormula:
    """The run's ``numerator`` over the sum of its ``parts`` (0 if that is 0)."""

    def formula(hours: Sequence[Any], run: Mapping[str, Any], fleet_size: int) -> float:
        whole = run[parts[0]]
        for part in parts[1:]:
            whole = whole + run[part]
        return run[numerator] / whole if whole else 0.0

    return formula


def _paper_reward(hour: Any) -> float:
    mean_wait = hour.wait_cost / hour.n_waiting_clients if hour.n_waiting_clients else 0.0
    mean_empty = hour.empty_cost / hour.n_empty_vehicles if hour.n_empty_vehicles else 0.0
    mean_parking = hour.parking_cost / hour.n_parked_vehicles if hour.n_parked_vehicles else 0.0
    return -(mean_wait + mean_empty + mean_parking)


def _total_cost(hour: Any) -> float:
    return hour.wait_cost + hour.empty_cost + hour.parking_cost


def _profit(hour: Any) -> float:
    return hour.revenue - hour.vehicle_time_cost - hour.empty_cost - hour.parking_cost


_STEP_MINUTES = "step_minutes"
"""The run's step length, handed to the run formulas by `summarize` (not a KPI)."""


def _trips_per_vehicle_per_day(hours: Sequence[Any], run: Mapping[str, Any], fleet: int) -> float:
    days = len(hours) * run[_STEP_MINUTES] / (60 * 24)
    return run["served"] / fleet / days


_ALL = frozenset({WEEK, EVAL, REPORT})
_WEEK_EVAL = frozenset({WEEK, EVAL})

# The order is that of `HourMetrics`'s fields and of `EpisodeSummary`'s: env infos, CSVs and
# ``savmarl simulate --json`` list them so. A new KPI may go anywhere (it is new in all of them).
KPIS: tuple[Kpi, ...] = (
    Kpi("requests", int, "clients", "Clients who requested a trip.", slot=REQUESTS,
        records=_WEEK_EVAL, shown=("requests generated", "{requests:,}")),
    Kpi("served", int, "clients", "Clients picked up.", slot=SERVED, records=_WEEK_EVAL,
        shown=("served", "{served:,} ({served_share:.2%})")),
    Kpi("abandoned", int, "clients",
        "Clients who gave up after waiting ``max_wait_min`` unassigned.", slot=ABANDONED,
        records=_WEEK_EVAL, shown=("abandoned", "{abandoned:,}")),
    Kpi("waiting", int, "clients",
        "Clients still waiting for pick-up at the hour's end (queued or with a vehicle en route).",
        slot=WAITING_AT_END, run=LAST, run_name="waiting_at_end",
        shown=("still waiting", "{waiting_at_end:,}")),
    Kpi("queued", int, "clients", "Of those, clients not yet assigned a vehicle.",
        slot=QUEUED_AT_END, run=None),
    Kpi("served_share", float, "share", "served / requests.", run=ratio("served", "requests"),
        records=frozenset({REPORT})),
    Kpi("mean_wait_min", float, "min", "Mean full wait of the clients picked up (0 if none).",
        derive=per_served(WAIT_SUM_MIN), run=SERVED_MEAN, records=_ALL,
        shown=("mean wait", "{mean_wait_min:.1f} min")),
    Kpi("p95_wait_min", float, "min",
        "95th percentile of the same waits (0 if none); a run's is the served-weighted mean of "
        "its hours'.", slot=WAIT_P95_MIN, run=SERVED_MEAN,
        shown=("95th-percentile wait", "{p95_wait_min:.1f} min (hourly, served-weighted)")),
    Kpi("empty_km", float, "km",
        "Km driven without a client: relocation, cruising for parking and pick-up legs.",
        slot=EMPTY_KM, records=frozenset({EVAL}),
        shown=("empty km", "{empty_km:,.0f} ({empty_km_share:.1%} of km)")),
    Kpi("occupied_km", float, "km", "Km driven with a client on board.", slot=OCCUPIED_KM,
        shown=("occupied km", "{occupied_km:,.0f}")),
    Kpi("empty_km_share", float, "share", "empty_km / (empty_km + occupied_km).",
        run=ratio("empty_km", "empty_km", "occupied_km"), records=_ALL),
    Kpi("parked_vehicle_hours", float, "vehicle-hours", "Time vehicles spent parked.",
        slot=PARKED_VEHICLE_HOURS,
        shown=("parked vehicle-hours", "{parked_vehicle_hours:,.0f}")),
    Kpi("parking_cost", float, "$", "Parking fees paid, pro rata of time parked.",
        slot=PARKING_COST, records=_ALL, shown=("parking cost", "${parking_cost:,.0f}")),
    Kpi("empty_cost", float, "$", "empty_km times the scenario's energy cost per km.",
        derive=energy_cost(EMPTY_KM), records=_ALL,
        shown=("empty-driving cost", "${empty_cost:,.0f}")),
    Kpi("wait_cost", float, "$",
        "Sum over waiting clients of value of time times the wait inside the hour.",
        slot=WAIT_COST, records=_ALL, shown=("wait cost", "${wait_cost:,.0f}")),
    Kpi("total_cost", float, "$", "What it cost in dollars: waiting, empty driving and parking.",
        of_hour=_total_cost, records=_ALL, shown=("total cost", "${total_cost:,.0f}")),
    Kpi("paper_reward", float, "reward",
        "The study's reward: minus the sum of the three mean costs (a run's: the sum of its "
        "hours').", of_hour=_paper_reward, records=_WEEK_EVAL),
    Kpi("total_cost_reward", float, "reward", "Minus the total cost.",
        run=lambda hours, run, fleet_size: -run["total_cost"]),
    Kpi("utilisation", float, "share",
        "Share of the fleet's time spent with a client on board (a run's: the mean hour's).",
        derive=per_vehicle_hour(IN_SERVICE_VEHICLE_HOURS), run=MEAN, records=_ALL,
        shown=("utilisation", "{utilisation:.1%}")),
    Kpi("n_waiting_clients", int, "clients", "|W|: clients who waited during the hour.",
        slot=N_WAITING_CLIENTS, run=None),
    Kpi("n_empty_vehicles", int, "vehicles", "|ET|: vehicles that drove empty during the hour.",
        slot=N_EMPTY_VEHICLES, run=None),
    Kpi("n_parked_vehicles", int, "vehicles", "|P|: vehicles parked during the hour.",
        slot=N_PARKED_VEHICLES, run=None),
    Kpi("trips_per_vehicle_per_day", float, "trips", "Clients served per vehicle and day.",
        run=_trips_per_vehicle_per_day, records=frozenset({REPORT}),
        shown=("trips per SAV per day", "{trips_per_vehicle_per_day:.1f}")),
    Kpi("relocations", int, "legs", "Relocation legs started.", slot=RELOCATIONS,
        records=frozenset({EVAL}), shown=("relocations", "{relocations:,}")),
    Kpi("cruises", int, "legs", "Legs started to look for parking.", slot=CRUISES, run=None),
    Kpi("empty_vehicle_hours", float, "vehicle-hours",
        "Time vehicles spent driving without a client.", slot=EMPTY_VEHICLE_HOURS),
    Kpi("revenue", float, "$",
        "Fares of the clients picked up (0 in a scenario without fares).", slot=REVENUE),
    Kpi("vehicle_time_cost", float, "$",
        "Minutes driven, occupied or empty, times the scenario's vehicle cost per minute.",
        slot=VEHICLE_TIME_COST),
    Kpi("profit", float, "$",
        "revenue minus vehicle_time_cost, empty_cost and parking_cost (the profit reward).",
        of_hour=_profit),
)  # fmt: skip
"""Every KPI, in the order of `HourMetrics`'s and `EpisodeSummary`'s fields."""


def kpi(name: str) -> Kpi:
    """The declaration of the KPI ``name`` (its hourly or its summary name)."""
    for declared in KPIS:
        if name in (declared.name, declared.summary_name):
            return declared
    raise KeyError(f"no KPI {name!r}")


def kpis_of(record: str, kpis: Sequence[Kpi] = KPIS) -> tuple[Kpi, ...]:
    """The KPIs that ``record`` (one of `RECORDS`) carries, in declaration order."""
    if record not in RECORDS:
        raise ValueError(f"kpis_of: got {record!r}, expected one of {RECORDS}")
    return tuple(k for k in kpis if record in k.records)


def kpi_names(record: str, kpis: Sequence[Kpi] = KPIS) -> tuple[str, ...]:
    """The (summary) names of the KPIs ``record`` carries, in declaration order."""
    return tuple(k.summary_name for k in kpis_of(record, kpis))


def stored_order(names: Sequence[str], stored: Sequence[str]) -> list[str]:
    """``names`` in the order files already written have them: the ``stored`` ones first, in
    their order, then the others (added since) in theirs."""
    return [n for n in stored if n in names] + [n for n in names if n not in stored]


def made_in(cls: type, module: str) -> type:
    """``cls``, a class `dataclasses.make_dataclass` made, named as defined in ``module`` (for
    pickling and reprs; Python 3.11's make_dataclass has no ``module``)."""
    cls.__module__ = module
    return cls


def _made_here(cls: type) -> type:
    return made_in(cls, __name__)


def _type_name(kind: type) -> str:
    # the fields' annotations stay the strings they were under postponed evaluation
    return kind.__name__


# ------------------------------------------------------------------------------ the hour
_HOUR_OWN = (
    ("hour", "Step index since the episode started (the hour, at the default 60-minute steps)."),
    ("hour_of_week", "The hour of week the step lies in; 0 is Monday 00:00-01:00."),
)
_HOUR_PROPERTIES_STORED = ("paper_reward", "total_cost")
"""The derived entries of `HourMetrics.as_dict` in the order env infos have had them."""


class _HourMethods:
    """What `HourMetrics` adds to its fields."""

    __slots__ = ()

    def reward(self, kind: str, fleet_size: int | None = None) -> float:
        """The hour's reward ``kind`` (`hour_reward`); ``"cost_per_vehicle"`` needs the fleet
        size."""
        return hour_reward(self, kind, fleet_size)

    @classmethod
    def from_dict(cls, values: Mapping[str, float | int]) -> HourMetrics:
        """The inverse of `as_dict` (derived entries such as the rewards are ignored)."""
        return cls(**{f.name: values[f.name] for f in dataclasses.fields(cls)})

    def as_dict(self) -> dict[str, float | int]:
        """Every field, then the derived entries (both rewards), for logs and ``info``."""
        # the fields are scalars: read them directly (dataclasses.asdict deep-copies each one,
        # half the cost of an env step's info)
        return {name: getattr(self, name) for name in HOUR_ENTRIES}


def _field(declared: Kpi) -> tuple[str, str, dataclasses.Field]:
    metadata = {"unit": declared.unit, "doc": declared.doc}
    return declared.name, _type_name(declared.type), dataclasses.field(metadata=metadata)


def _describe(title: str, rows: Sequence[tuple[str, str, str]]) -> str:
    lines = [title, "", "Fields (name, unit: meaning):", ""]
    lines += [f"* ``{name}``{f' ({unit})' if unit else ''}: {doc}" for name, unit, doc in rows]
    return "\n".join(lines)


def hour_metrics_class(kpis: Sequence[Kpi]) -> type:
    """The frozen dataclass of an hour's metrics that the declarations ``kpis`` make: the hour,
    its hour of the week, a field per hourly KPI and a property per derived one (`HourMetrics`
    is made from `KPIS`; tests pass others to see it grow)."""
    fields = [(name, "int", dataclasses.field(metadata={"unit": "", "doc": doc}))
              for name, doc in _HOUR_OWN]  # fmt: skip
    fields += [_field(k) for k in kpis if k.hourly == "field"]
    namespace: dict[str, Any] = {
        k.name: property(k.of_hour, doc=k.doc) for k in kpis if k.hourly == "property"
    }
    rows = [(n, "", d) for n, d in _HOUR_OWN]
    rows += [(k.name, k.unit, k.doc) for k in kpis if k.hourly is not None]
    namespace["__doc__"] = _describe(
        "What happened in one simulated hour, one field per hourly `Kpi` of `KPIS` (the derived "
        "ones are properties).",
        rows,
    )
    return _made_here(dataclasses.make_dataclass(
        "HourMetrics", fields, bases=(_HourMethods,), namespace=namespace, frozen=True
    ))  # fmt: skip


HourMetrics = hour_metrics_class(KPIS)
"""What happened in one simulated hour: a frozen dataclass made from `KPIS` (see its doc)."""
HOUR_ENTRIES: tuple[str, ...] = (
    *(f.name for f in dataclasses.fields(HourMetrics)),
    *stored_order([k.name for k in KPIS if k.hourly == "property"], _HOUR_PROPERTIES_STORED),
)
"""The keys of `HourMetrics.as_dict`, in order: the fields, then the derived entries."""
_HOUR_READERS = tuple((k.name, k.type, k.slot, k.derive) for k in KPIS if k.hourly == "field")


def hour_metrics(
    out: np.ndarray, hour: int, hour_of_week: int, fleet_size: int, energy_cost_per_km: float
) -> HourMetrics:
    """Build `HourMetrics` from the kernel's output vector."""
    values: dict[str, Any] = {"hour": hour, "hour_of_week": hour_of_week}
    row = out.tolist()  # Python floats: the same values, read far faster than numpy scalars
    for name, kind, slot, derive in _HOUR_READERS:
        values[name] = kind(
            row[slot] if derive is None else derive(row, fleet_size, energy_cost_per_km)
        )
    return HourMetrics(**values)


def hour_reward(metrics: HourMetrics, kind: str, fleet_size: int | None = None) -> float:
    """A step's reward of ``kind``, one of `savmarl.vocabulary.REWARDS`.

    ``"paper"``: the study's (`HourMetrics.paper_reward`); ``"total_cost"``: minus the step's
    dollars; ``"cost_per_vehicle"``: those dollars per vehicle of a fleet of ``fleet_size``;
    ``"profit"``: `HourMetrics.profit` (fares minus vehicle time, empty driving and parking).
    """
    if kind == "paper":
        return metrics.paper_reward
    if kind == "total_cost":
        return -metrics.total_cost
    if kind == "cost_per_vehicle":
        if fleet_size is None:
            raise ValueError("reward: 'cost_per_vehicle' needs the fleet size")
        return -metrics.total_cost / fleet_size
    if kind == "profit":
        return metrics.profit
    raise ValueError(f"reward: got {kind!r}, expected one of {REWARDS}")


# ------------------------------------------------------------------------------- the run
def episode_summary_class(kpis: Sequence[Kpi]) -> type:
    """The frozen dataclass of a run's KPIs that the declarations ``kpis`` make: the hours and
    a field per KPI with a run value (`EpisodeSummary` is made from `KPIS`)."""
    declared = [k for k in kpis if k.run is not None]
    fields = [("hours", "int", dataclasses.field(metadata={"unit": "hours", "doc": "Hours."}))]
    fields += [
        (k.summary_name, _type_name(k.type),
         dataclasses.field(metadata={"unit": k.unit, "doc": k.doc}))
        for k in declared
    ]  # fmt: skip
    rows = [("hours", "", "Decision steps simulated (hours at the default 60-minute steps).")]
    rows += [(k.summary_name, k.unit, k.doc) for k in declared]
    doc = _describe("KPIs of a whole run aggregated from its hours, one per `Kpi` of `KPIS`.", rows)
    return _made_here(
        dataclasses.make_dataclass(
            "EpisodeSummary", fields, namespace={"__doc__": doc}, frozen=True
        )
    )


EpisodeSummary = episode_summary_class(KPIS)
"""KPIs of a whole run: a frozen dataclass made from `KPIS` (see its doc)."""
_RUN_KPIS = tuple(k for k in KPIS if k.run is not None)


def _aggregate(declared: Kpi, hours: Sequence[Any], run: Mapping[str, Any], fleet: int) -> Any:
    how, name = declared.run, declared.name
    if callable(how):
        return how(hours, run, fleet)
    if how == LAST:
        return getattr(hours[-1], name)
    total = sum(getattr(h, name) for h in hours)
    if how == SUM:
        return total
    if how == MEAN:
        return total / len(hours)
    served = sum(h.served for h in hours)
    weighted = sum(getattr(h, name) * h.served for h in hours)
    return weighted / served if served else 0.0


def summarize(hours: list[HourMetrics], fleet_size: int, step_minutes: int = 60) -> EpisodeSummary:
    """Aggregate a run's per-step metrics into its `EpisodeSummary`, each KPI as it declares;
    ``step_minutes`` is the length of the run's steps."""
    if not hours:
        raise ValueError("summarize: no hours to summarize")
    run: dict[str, Any] = {_STEP_MINUTES: step_minutes}
    for declared in _RUN_KPIS:
        run[declared.summary_name] = _aggregate(declared, hours, run, fleet_size)
    del run[_STEP_MINUTES]
    # a cost that overflowed is no result: refuse it rather than report "Infinity" as one
    if not math.isfinite(run["total_cost"]):
        raise SavmarlError(
            f"the run's total cost is {run['total_cost']}, not a finite number of dollars: a "
            "distance, price or value of time in the scenario is too large to add up"
        )
    return EpisodeSummary(hours=len(hours), **run)


def shown_rows(summary: EpisodeSummary, kpis: Sequence[Kpi] = KPIS) -> list[tuple[str, str]]:
    """The ``(label, value)`` rows of a run's KPIs as ``savmarl simulate`` prints them: those
    with a `Kpi.shown`, in declaration order, then the dollars: the reward's terms in its
    order (waiting, empty driving, parking), any other dollars, and the total last."""
    values = dataclasses.asdict(summary)
    shown = [k for k in kpis if k.shown is not None]
    terms = ("wait_cost", "empty_cost", "parking_cost")
    dollars = sorted(
        (k for k in shown if k.unit == "$"),
        key=lambda k: (k.name == "total_cost", terms.index(k.name) if k.name in terms else 3),
    )
    shown = [k for k in shown if k.unit != "$"] + dollars
    return [(k.shown[0], k.shown[1].format(**values)) for k in shown]
