"""The simulator's explicit state: a few arrays with named columns, advanced in place by the kernel.

The state is a named tuple of arrays because that is what numba compiles and caches without a
jitclass. It has few members on purpose: numba reference-counts every member of a tuple it
passes around, so one table per kind of thing (vehicles, zones, queue, heap) with named columns
is several times faster than one array per attribute.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# Vehicle states, as reported in metrics and observations.
PARKED = 0
CRUISING = 1  # idle, driving to the nearest zone with a free space (reserved on departure)
RELOCATING = 2  # idle, driving empty to the zone its hour's decision names
TO_PICKUP = 3  # assigned to a client, driving empty (possibly finishing a relocation first)
IN_SERVICE = 4  # a client on board
STATE_NAMES = ("parked", "cruising", "relocating", "to_pickup", "in_service")

# What a vehicle is doing on its current leg; decides what happens when the leg ends.
LEG_NONE = 0  # parked, no leg
LEG_CRUISE = 1
LEG_RELOCATE = 2
LEG_PICKUP = 3
LEG_SERVICE = 4

# Columns of SimState.vehicle_int.
STATE = 0
LEG = 1
ZONE = 2  # where the vehicle is parked, or where its current leg ends
LEG_ORIGIN = 3
LIST_POS = 4  # index in the zone's parked stack or moving list
EMPTY_STAMP = 5  # last hour in which the vehicle was counted as driving empty
PARKED_STAMP = 6  # last hour in which the vehicle was counted as parked
CLIENT_ORIGIN = 7  # the assigned client's, valid while TO_PICKUP or IN_SERVICE
CLIENT_DESTINATION = 8
CLIENT_STAMP = 9  # last hour in which the assigned client was counted as waiting
N_VEHICLE_INT = 10

# Columns of SimState.vehicle_float (minutes, km, $/h).
LEG_START = 0
LEG_END = 1
LEG_KM = 2
ACCOUNTED_UNTIL = 3  # time up to which the vehicle's costs are booked
CLIENT_REQUEST_TIME = 4
CLIENT_VOT = 5
CLIENT_PICKUP_TIME = 6
CLIENT_ACCOUNTED_UNTIL = 7  # time up to which the assigned client's wait is booked
N_VEHICLE_FLOAT = 8

# Columns of SimState.zone_int.
N_PARKED = 0
N_MOVING = 1  # idle moving vehicles (cruising or relocating) heading to the zone
RESERVED = 2  # spaces reserved by cruising vehicles
QZ_HEAD = 3  # the zone's oldest queued client (a queue row), valid while QZ_LEN > 0
QZ_TAIL = 4  # the zone's newest queued client
QZ_LEN = 5  # clients queued with their origin in the zone
N_ZONE_INT = 6

# Columns of SimState.heap_int.
HEAP_SEQ = 0
HEAP_VEHICLE = 1

# Columns of SimState.queue_float and SimState.queue_int.
Q_REQUEST_TIME = 0
Q_VOT = 1
Q_ACCOUNTED_UNTIL = 2
Q_ORIGIN = 0
Q_DESTINATION = 1
Q_STAMP = 2
Q_NEXT = 3  # the next queued client of the same origin zone, or -1
Q_ALIVE = 4  # 1 while queued; 0 once served or gone, until the hour's end compacts the ring
N_QUEUE_INT = 5

# Slots of SimState.counters.
HEAP_SIZE = 0
NEXT_SEQ = 1
QUEUE_HEAD = 2  # the oldest queued client's row
QUEUE_LEN = 3  # rows from the head to the newest, served ones inside the hour included
QUEUE_ALIVE = 4  # clients queued now
DRAWS = 5  # routing draws used this hour
N_COUNTERS = 6


class SimState(NamedTuple):
    """The whole mutable state of one simulation.

    ``vehicle_int`` and ``vehicle_float`` have one row per SAV; ``zone_int``, ``parked`` and
    ``moving`` one row per zone (``parked[z, :n_parked]`` is a stack, ``moving[z, :n_moving]``
    an unordered list); the event heap holds at most one pending leg end per vehicle, ordered
    by (time, insertion sequence); the queue is a ring buffer of unassigned clients in arrival
    order, threaded into one first-in-first-out list per origin zone (``zone_int[:, QZ_HEAD]``
    and ``Q_NEXT``). A client served from the middle of the ring is marked dead and the ring is
    compacted at the hour's end, so between hours it holds exactly the queued clients.
    """

    vehicle_int: np.ndarray
    vehicle_float: np.ndarray
    zone_int: np.ndarray
    parked: np.ndarray
    moving: np.ndarray
    heap_time: np.ndarray
    heap_int: np.ndarray
    queue_float: np.ndarray
    queue_int: np.ndarray
    counters: np.ndarray

    @property
    def vehicle_state(self) -> np.ndarray:
        """Each vehicle's state (PARKED .. IN_SERVICE)."""
        return self.vehicle_int[:, STATE]

    @property
    def vehicle_zone(self) -> np.ndarray:
        """Where each vehicle is parked, or where its current leg ends."""
        return self.vehicle_int[:, ZONE]


def initial_state(initial_vehicles: np.ndarray, queue_capacity: int = 1024) -> SimState:
    """All vehicles parked in their initial zones at time 0, no clients."""
    n = len(initial_vehicles)
    fleet = int(initial_vehicles.sum())
    vehicle_int = np.zeros((fleet, N_VEHICLE_INT), np.int64)
    vehicle_int[:, STATE] = PARKED
    vehicle_int[:, LEG] = LEG_NONE
    zone = np.repeat(np.arange(n, dtype=np.int64), initial_vehicles)
    vehicle_int[:, ZONE] = zone
    vehicle_int[:, LEG_ORIGIN] = zone
    vehicle_int[:, [EMPTY_STAMP, PARKED_STAMP, CLIENT_STAMP]] = -1
    zone_int = np.zeros((n, N_ZONE_INT), np.int64)
    parked = np.full((n, fleet), -1, np.int64)
    # vehicles are numbered zone by zone: a vehicle's place in its zone's list is its number
    # less the zone's first
    first = np.concatenate([[0], np.cumsum(initial_vehicles)[:-1]]).astype(np.int64)
    position = np.arange(fleet, dtype=np.int64) - first[zone]
    parked[zone, position] = np.arange(fleet, dtype=np.int64)
    vehicle_int[:, LIST_POS] = position
    zone_int[:, N_PARKED] = initial_vehicles
    queue_int = np.zeros((queue_capacity, N_QUEUE_INT), np.int64)
    queue_int[:, Q_STAMP] = -1
    queue_int[:, Q_NEXT] = -1
    return SimState(
        vehicle_int=vehicle_int,
        vehicle_float=np.zeros((fleet, N_VEHICLE_FLOAT)),
        zone_int=zone_int,
        parked=parked,
        moving=np.full((n, fleet), -1, np.int64),
        heap_time=np.zeros(fleet),
        heap_int=np.zeros((fleet, 2), np.int64),
        queue_float=np.zeros((queue_capacity, 3)),
        queue_int=queue_int,
        counters=np.zeros(N_COUNTERS, np.int64),
    )


def with_queue_capacity(state: SimState, capacity: int) -> SimState:
    """A state whose queue can hold ``capacity`` clients, the ring unrolled to start at 0."""
    old = len(state.queue_float)
    head = int(state.counters[QUEUE_HEAD])
    length = int(state.counters[QUEUE_LEN])
    order = (head + np.arange(length)) % old
    new_row = (np.arange(old) - head) % old  # where each old row goes
    queue_float = np.zeros((capacity, 3))
    queue_int = np.zeros((capacity, N_QUEUE_INT), np.int64)
    queue_int[:, Q_STAMP] = -1
    queue_int[:, Q_NEXT] = -1
    queue_float[:length] = state.queue_float[order]
    queue_int[:length] = state.queue_int[order]
    links = queue_int[:length, Q_NEXT]
    queue_int[:length, Q_NEXT] = np.where(links >= 0, new_row[np.maximum(links, 0)], -1)
    zone_int = state.zone_int.copy()
    queued = zone_int[:, QZ_LEN] > 0
    for column in (QZ_HEAD, QZ_TAIL):
        zone_int[queued, column] = new_row[zone_int[queued, column]]
    counters = state.counters.copy()
    counters[QUEUE_HEAD] = 0
    return state._replace(
        queue_float=queue_float, queue_int=queue_int, zone_int=zone_int, counters=counters
    )
