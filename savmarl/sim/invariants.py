"""Consistency checks of a running simulation, for tests and for debugging new dynamics."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from savmarl.sim.state import (
    ACCOUNTED_UNTIL,
    CRUISING,
    HEAP_SIZE,
    HEAP_VEHICLE,
    IN_SERVICE,
    LEG,
    LEG_CRUISE,
    LEG_END,
    LEG_KM,
    LEG_NONE,
    LEG_PICKUP,
    LEG_RELOCATE,
    LEG_SERVICE,
    LEG_START,
    LIST_POS,
    N_MOVING,
    N_PARKED,
    PARKED,
    Q_ALIVE,
    Q_NEXT,
    Q_ORIGIN,
    Q_REQUEST_TIME,
    QUEUE_ALIVE,
    QUEUE_HEAD,
    QUEUE_LEN,
    QZ_HEAD,
    QZ_LEN,
    QZ_TAIL,
    RELOCATING,
    RESERVED,
    STATE,
    TO_PICKUP,
    ZONE,
)

if TYPE_CHECKING:
    from savmarl.sim.simulator import Simulator


class InvariantError(AssertionError):
    """The simulator's state broke one of its invariants: a bug in the dynamics."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise InvariantError(message)


def check_invariants(sim: Simulator) -> None:
    """Raise `InvariantError` unless the state is consistent at the current hour boundary.

    Checks: every vehicle is in exactly one state and listed where that state says; parking
    never exceeds capacity; every moving vehicle has exactly one pending leg end, none in the
    past; no negative time or distance; requests = served + abandoned + waiting.
    """
    s = sim.state
    scenario = sim.scenario
    now = sim.time_min
    vi, vf = s.vehicle_int, s.vehicle_float
    state, leg, zone = vi[:, STATE], vi[:, LEG], vi[:, ZONE]
    fleet = scenario.fleet_size
    n = scenario.n_zones

    _require(len(state) == fleet, f"{len(state)} vehicles, fleet is {fleet}")
    counts = np.bincount(state, minlength=5)
    _require(len(counts) == 5 and counts.sum() == fleet, f"vehicle states out of range: {counts}")
    _require(bool(np.all((zone >= 0) & (zone < n))), "a vehicle is in no zone")

    parked = state == PARKED
    _require(bool(np.all(leg[parked] == LEG_NONE)), "a parked vehicle is on a leg")
    _require(bool(np.all(leg[~parked] != LEG_NONE)), "a moving vehicle has no leg")
    allowed = {
        CRUISING: (LEG_CRUISE,),
        RELOCATING: (LEG_RELOCATE,),
        TO_PICKUP: (LEG_RELOCATE, LEG_CRUISE, LEG_PICKUP),
        IN_SERVICE: (LEG_SERVICE,),
    }
    for st, legs in allowed.items():
        _require(bool(np.all(np.isin(leg[state == st], legs))), f"state {st} on a wrong leg")

    n_parked = s.zone_int[:, N_PARKED]
    _require(
        bool(np.array_equal(n_parked, np.bincount(zone[parked], minlength=n))),
        "parked stacks disagree with parked vehicles",
    )
    for z in range(n):
        listed = s.parked[z, : n_parked[z]]
        _require(bool(np.all(zone[listed] == z) and np.all(state[listed] == PARKED)), "stack")
        _require(bool(np.array_equal(vi[listed, LIST_POS], np.arange(n_parked[z]))), "stack pos")
    idle_moving = (state == CRUISING) | (state == RELOCATING)
    n_moving = s.zone_int[:, N_MOVING]
    _require(
        bool(np.array_equal(n_moving, np.bincount(zone[idle_moving], minlength=n))),
        "moving lists disagree with idle moving vehicles",
    )
    for z in range(n):
        listed = s.moving[z, : n_moving[z]]
        _require(bool(np.all(idle_moving[listed]) and np.all(zone[listed] == z)), "moving list")
        _require(bool(np.array_equal(vi[listed, LIST_POS], np.arange(n_moving[z]))), "list pos")
    reserved = s.zone_int[:, RESERVED]
    _require(
        bool(np.array_equal(reserved, np.bincount(zone[state == CRUISING], minlength=n))),
        "reservations disagree with cruising vehicles",
    )
    _require(bool(np.all(reserved >= 0)), "negative reservation")
    occupied = n_parked + reserved
    over = np.flatnonzero(occupied > scenario.parking_spaces)
    _require(over.size == 0, f"parking over capacity in zones {over.tolist()}")

    heap_size = int(s.counters[HEAP_SIZE])
    in_heap = s.heap_int[:heap_size, HEAP_VEHICLE]
    _require(heap_size == int((~parked).sum()), "heap size differs from moving vehicles")
    _require(len(np.unique(in_heap)) == heap_size, "a vehicle has two pending leg ends")
    _require(bool(np.all(~parked[in_heap])), "a parked vehicle has a pending leg end")
    _require(bool(np.all(s.heap_time[:heap_size] >= now)), "a leg end lies in the past")
    _require(bool(np.all(vf[~parked, LEG_END] > vf[~parked, LEG_START])), "a leg of no time")
    _require(bool(np.all(vf[:, LEG_KM] >= 0)), "negative distance")
    _require(bool(np.all(vf[:, ACCOUNTED_UNTIL] <= now + 1e-9)), "costs booked in the future")
    _require(bool(np.all(leg[state == TO_PICKUP] != LEG_SERVICE)), "picked-up client waiting")
    _require(int((leg == LEG_PICKUP).sum()) <= int((state == TO_PICKUP).sum()), "pickup legs")

    _check_queues(sim)

    totals = sim.totals
    _require(
        totals["requests"] == totals["served"] + totals["abandoned"] + sim.waiting_clients(),
        f"requests {totals['requests']} != served {totals['served']} + abandoned "
        f"{totals['abandoned']} + waiting {sim.waiting_clients()}",
    )


def _check_queues(sim: Simulator) -> None:
    """Between hours the ring holds exactly the queued clients, in arrival order, and each
    zone's list holds its clients in that order; no parked vehicle reaches a queued client."""
    s = sim.state
    capacity = len(s.queue_int)
    head, span = int(s.counters[QUEUE_HEAD]), int(s.counters[QUEUE_LEN])
    rows = (head + np.arange(span)) % capacity
    _require(span == int(s.counters[QUEUE_ALIVE]), "served clients left in the queue's ring")
    _require(bool(np.all(s.queue_int[rows, Q_ALIVE] == 1)), "a dead row between hours")
    times = s.queue_float[rows, Q_REQUEST_TIME]
    _require(bool(np.all(np.diff(times) >= 0)), "the queue is not in arrival order")
    zone_int = s.zone_int
    _require(int(zone_int[:, QZ_LEN].sum()) == span, "zone queues disagree with the ring")
    for z in np.flatnonzero(zone_int[:, QZ_LEN]):
        listed, j = [], int(zone_int[z, QZ_HEAD])
        while j >= 0 and len(listed) <= span:
            listed.append(j)
            j = int(s.queue_int[j, Q_NEXT])
        _require(len(listed) == zone_int[z, QZ_LEN], f"zone {z}'s queue has a wrong length")
        _require(listed[-1] == zone_int[z, QZ_TAIL], f"zone {z}'s queue has a wrong tail")
        _require(bool(np.all(s.queue_int[listed, Q_ORIGIN] == z)), f"zone {z}'s queue mixes")
        ages = (np.array(listed) - head) % capacity
        _require(bool(np.all(np.diff(ages) > 0)), f"zone {z}'s queue is out of order")
    if span and sim.hour > 0:
        # the last hour's travel times decided every match made in it
        tt = sim.scenario.travel_time_min[(sim.hour_of_week - 1) % 168 % 24]
        parked = zone_int[:, N_PARKED] > 0
        queued = zone_int[:, QZ_LEN] > 0
        reach = tt[np.ix_(parked, queued)] <= sim.scenario.max_pickup_min
        _require(not bool(reach.any()), "a parked vehicle reaches a queued client")
