"""Every KPI and both rewards, defined once.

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
The ``total_cost`` reward is ``-(wait_cost + empty_cost + parking_cost)``, what an operator pays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from savmarl.vocabulary import REWARDS

# Slots of the kernel's per-hour output vector.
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
N_SLOTS = 18


@dataclass(frozen=True)
class HourMetrics:
    """What happened in one simulated hour. Costs in $, distances in km, times in minutes."""

    hour: int
    """Hour index since the episode started."""
    hour_of_week: int
    """0 is Monday 00:00-01:00."""
    requests: int
    """Clients who requested a trip during the hour."""
    served: int
    """Clients picked up during the hour."""
    abandoned: int
    """Clients who gave up during the hour after waiting ``max_wait_min`` unassigned."""
    waiting: int
    """Clients still waiting for pick-up at the hour's end (queued or with a vehicle en route)."""
    queued: int
    """Of those, clients not yet assigned a vehicle."""
    mean_wait_min: float
    """Mean full wait of the clients picked up in the hour (0 if none)."""
    p95_wait_min: float
    """95th percentile of the same waits (0 if none)."""
    empty_km: float
    """Km driven without a client: relocation, cruising for parking and pick-up legs."""
    occupied_km: float
    """Km driven with a client on board."""
    parked_vehicle_hours: float
    parking_cost: float
    """Parking fees paid, pro rata of time parked."""
    empty_cost: float
    """empty_km times the scenario's energy cost per km."""
    wait_cost: float
    """Sum over waiting clients of value of time times the wait inside the hour."""
    utilisation: float
    """Share of the fleet's time spent with a client on board."""
    n_waiting_clients: int
    """|W|: clients who waited during the hour."""
    n_empty_vehicles: int
    """|ET|: vehicles that drove empty during the hour."""
    n_parked_vehicles: int
    """|P|: vehicles parked during the hour."""
    relocations: int
    """Relocation legs started."""
    cruises: int
    """Legs started to look for parking."""

    @property
    def paper_reward(self) -> float:
        """The study's hourly reward: minus the sum of the three mean costs."""
        mean_wait = self.wait_cost / self.n_waiting_clients if self.n_waiting_clients else 0.0
        mean_empty = self.empty_cost / self.n_empty_vehicles if self.n_empty_vehicles else 0.0
        mean_parking = self.parking_cost / self.n_parked_vehicles if self.n_parked_vehicles else 0.0
        return -(mean_wait + mean_empty + mean_parking)

    @property
    def total_cost(self) -> float:
        """What the hour cost in dollars: waiting, empty driving and parking."""
        return self.wait_cost + self.empty_cost + self.parking_cost

    def reward(self, kind: str) -> float:
        """``"paper"`` (the study's) or ``"total_cost"`` (minus the dollars spent)."""
        if kind == "paper":
            return self.paper_reward
        if kind == "total_cost":
            return -self.total_cost
        raise ValueError(f"reward: got {kind!r}, expected one of {REWARDS}")

    @classmethod
    def from_dict(cls, values: Mapping[str, float | int]) -> HourMetrics:
        """The inverse of `as_dict` (derived entries such as the rewards are ignored)."""
        return cls(**{f.name: values[f.name] for f in dataclasses.fields(cls)})

    def as_dict(self) -> dict[str, float | int]:
        """Every field plus both rewards, for logs and ``info``."""
        # the fields are scalars: read them directly (dataclasses.asdict deep-copies each one,
        # half the cost of an env step's info)
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values["paper_reward"] = self.paper_reward
        values["total_cost"] = self.total_cost
        return values


def hour_metrics(
    out: np.ndarray, hour: int, hour_of_week: int, fleet_size: int, energy_cost_per_km: float
) -> HourMetrics:
    """Build `HourMetrics` from the kernel's output vector."""
    served = int(out[SERVED])
    return HourMetrics(
        hour=hour,
        hour_of_week=hour_of_week,
        requests=int(out[REQUESTS]),
        served=served,
        abandoned=int(out[ABANDONED]),
        waiting=int(out[WAITING_AT_END]),
        queued=int(out[QUEUED_AT_END]),
        mean_wait_min=float(out[WAIT_SUM_MIN] / served) if served else 0.0,
        p95_wait_min=float(out[WAIT_P95_MIN]),
        empty_km=float(out[EMPTY_KM]),
        occupied_km=float(out[OCCUPIED_KM]),
        parked_vehicle_hours=float(out[PARKED_VEHICLE_HOURS]),
        parking_cost=float(out[PARKING_COST]),
        empty_cost=float(out[EMPTY_KM] * energy_cost_per_km),
        wait_cost=float(out[WAIT_COST]),
        utilisation=float(out[IN_SERVICE_VEHICLE_HOURS] / fleet_size),
        n_waiting_clients=int(out[N_WAITING_CLIENTS]),
        n_empty_vehicles=int(out[N_EMPTY_VEHICLES]),
        n_parked_vehicles=int(out[N_PARKED_VEHICLES]),
        relocations=int(out[RELOCATIONS]),
        cruises=int(out[CRUISES]),
    )


@dataclass(frozen=True)
class EpisodeSummary:
    """KPIs of a whole run, aggregated from its hours."""

    hours: int
    requests: int
    served: int
    abandoned: int
    waiting_at_end: int
    served_share: float
    """served / requests."""
    mean_wait_min: float
    """Mean full wait over all clients picked up."""
    p95_wait_min: float
    """Served-weighted mean of the hourly 95th percentiles (an approximation of the run's)."""
    empty_km: float
    occupied_km: float
    empty_km_share: float
    """empty_km / (empty_km + occupied_km)."""
    parked_vehicle_hours: float
    parking_cost: float
    empty_cost: float
    wait_cost: float
    total_cost: float
    paper_reward: float
    """Sum of the hourly study rewards (the study's weekly reward over one week)."""
    total_cost_reward: float
    utilisation: float
    """Mean hourly utilisation."""
    trips_per_vehicle_per_day: float
    relocations: int


def summarize(hours: list[HourMetrics], fleet_size: int) -> EpisodeSummary:
    """Aggregate a run's hourly metrics."""
    if not hours:
        raise ValueError("summarize: no hours to summarize")
    total = lambda name: sum(getattr(h, name) for h in hours)  # noqa: E731
    served = total("served")
    requests = total("requests")
    empty_km, occupied_km = total("empty_km"), total("occupied_km")
    wait_sum = sum(h.mean_wait_min * h.served for h in hours)
    p95 = sum(h.p95_wait_min * h.served for h in hours)
    total_cost = total("total_cost")
    return EpisodeSummary(
        hours=len(hours),
        requests=requests,
        served=served,
        abandoned=total("abandoned"),
        waiting_at_end=hours[-1].waiting,
        served_share=served / requests if requests else 0.0,
        mean_wait_min=wait_sum / served if served else 0.0,
        p95_wait_min=p95 / served if served else 0.0,
        empty_km=empty_km,
        occupied_km=occupied_km,
        empty_km_share=empty_km / (empty_km + occupied_km) if empty_km + occupied_km else 0.0,
        parked_vehicle_hours=total("parked_vehicle_hours"),
        parking_cost=total("parking_cost"),
        empty_cost=total("empty_cost"),
        wait_cost=total("wait_cost"),
        total_cost=total_cost,
        paper_reward=total("paper_reward"),
        total_cost_reward=-total_cost,
        utilisation=total("utilisation") / len(hours),
        trips_per_vehicle_per_day=served / fleet_size / (len(hours) / 24),
        relocations=total("relocations"),
    )
