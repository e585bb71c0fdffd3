"""The event loop that advances a `SimState` by one decision step, compiled with numba.

Events inside a step are processed in time order. Simultaneous events resolve by a fixed
priority, then insertion order: a vehicle's leg ending first (so a vehicle freed at time t can
serve a request of time t), then a client giving up, then a new request. Vehicle leg ends at
the same time resolve by the order in which the legs were planned.

Rules (see docs/simulator.md for the full model):

* A new request takes the available vehicle (parked, cruising or relocating) with the
  smallest time to reach its origin, if that time is within the pick-up radius
  ``max_pickup``. A parked vehicle in zone z needs ``tte[z, o]`` (the empty travel time); a
  moving idle vehicle first finishes its leg to zone z, then needs ``tte[z, o]``. Ties go to
  the zone nearer in the hour's empty travel times, then to a parked vehicle, then to the
  vehicle listed first. Under zone matching (``zone_only``) only vehicles of the origin zone
  itself (parked there or on a leg ending there) count.
* With no vehicle in reach the client joins the queue of their origin zone. A vehicle that
  becomes free in zone z (a drop-off, or an idle leg's end) serves the oldest queued client
  whose origin it reaches within the radius; at each hour's start, after the hour's
  rebalancing, parked vehicles do the same, zone by zone. A queued client gives up after
  ``max_wait`` minutes unassigned, or (``lose_at_step_end``) at the end of the step they
  requested in; an assigned client always waits for the vehicle.
* A vehicle that drops a client in zone z with nobody in reach queued drives empty to the
  zone the hour's routing gives: ``route_dest[z]``, or, where that is -1, a zone drawn from
  ``route_cdf[z]`` with the hour's next uniform draw. At the start of each hour
  ``rebalance[i, j]`` vehicles parked in zone i leave for zone j. At its destination a vehicle
  parks if a space is free, else it reserves a space in the nearest zone (by travel time) with
  one and cruises there.
* Travel time of a leg is that of the hour of day in which the leg is planned: ``tt`` for a
  trip with a client on board, ``tte`` for an empty leg. A step never crosses an hour.
* A client picked up pays ``fare[hour of day, origin, destination]``; a driving vehicle costs
  ``vehicle_cost`` dollars a minute.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from savmarl.sim import metrics as m
from savmarl.sim.state import (
    ACCOUNTED_UNTIL,
    CLIENT_ACCOUNTED_UNTIL,
    CLIENT_DESTINATION,
    CLIENT_ORIGIN,
    CLIENT_PICKUP_TIME,
    CLIENT_REQUEST_TIME,
    CLIENT_STAMP,
    CLIENT_VOT,
    CRUISING,
    DRAWS,
    EMPTY_STAMP,
    HEAP_SEQ,
    HEAP_SIZE,
    HEAP_VEHICLE,
    IN_SERVICE,
    LEG,
    LEG_CRUISE,
    LEG_END,
    LEG_KM,
    LEG_NONE,
    LEG_ORIGIN,
    LEG_PICKUP,
    LEG_RELOCATE,
    LEG_SERVICE,
    LEG_START,
    LIST_POS,
    N_MOVING,
    N_PARKED,
    N_QUEUE_INT,
    NEXT_SEQ,
    PARKED,
    PARKED_STAMP,
    Q_ACCOUNTED_UNTIL,
    Q_ALIVE,
    Q_DESTINATION,
    Q_NEXT,
    Q_ORIGIN,
    Q_REQUEST_TIME,
    Q_STAMP,
    Q_VOT,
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

_INF = np.inf
# The kernel allocates nothing, so it runs without numba's reference counting (_nrt=False),
# which otherwise costs more than the simulation itself; small helpers are inlined.
_jit = njit(cache=True, inline="always", _nrt=False)


# ---------------------------------------------------------------- event heap of leg ends
@_jit
def _before(s, a, b):
    ta, tb = s.heap_time[a], s.heap_time[b]
    return ta < tb or (ta == tb and s.heap_int[a, HEAP_SEQ] < s.heap_int[b, HEAP_SEQ])


@_jit
def _swap(s, a, b):
    h, hi = s.heap_time, s.heap_int
    h[a], h[b] = h[b], h[a]
    for c in range(2):
        hi[a, c], hi[b, c] = hi[b, c], hi[a, c]


@_jit
def _heap_push(s, time, vehicle):
    i = s.counters[HEAP_SIZE]
    s.heap_time[i] = time
    s.heap_int[i, HEAP_SEQ] = s.counters[NEXT_SEQ]
    s.heap_int[i, HEAP_VEHICLE] = vehicle
    s.counters[NEXT_SEQ] += 1
    s.counters[HEAP_SIZE] += 1
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(s, i, parent):
            break
        _swap(s, i, parent)
        i = parent


@_jit
def _heap_pop(s):
    vehicle = s.heap_int[0, HEAP_VEHICLE]
    size = s.counters[HEAP_SIZE] - 1
    s.counters[HEAP_SIZE] = size
    if size > 0:
        _swap(s, 0, size)
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and _before(s, child + 1, child):
                child += 1
            if not _before(s, child, i):
                break
            _swap(s, i, child)
            i = child
    return vehicle


# ---------------------------------------------------------------- zone lists
@_jit
def _push_parked(s, v, z):
    k = s.zone_int[z, N_PARKED]
    s.parked[z, k] = v
    s.vehicle_int[v, LIST_POS] = k
    s.zone_int[z, N_PARKED] = k + 1


@_jit
def _pop_parked(s, z):
    k = s.zone_int[z, N_PARKED] - 1
    s.zone_int[z, N_PARKED] = k
    return s.parked[z, k]


@_jit
def _add_moving(s, v, z):
    k = s.zone_int[z, N_MOVING]
    s.moving[z, k] = v
    s.vehicle_int[v, LIST_POS] = k
    s.zone_int[z, N_MOVING] = k + 1


@_jit
def _remove_moving(s, v, z):
    k = s.vehicle_int[v, LIST_POS]
    last = s.zone_int[z, N_MOVING] - 1
    other = s.moving[z, last]
    s.moving[z, k] = other
    s.vehicle_int[other, LIST_POS] = k
    s.zone_int[z, N_MOVING] = last


@_jit
def _free_spaces(s, spaces, z):
    return spaces[z] - s.zone_int[z, N_PARKED] - s.zone_int[z, RESERVED]


# ---------------------------------------------------------------- cost booking
@_jit
def _book_vehicle(s, v, t, fee, vehicle_cost, hour, out):
    """Book vehicle v's parking or driving from its last booking up to time t."""
    vi, vf = s.vehicle_int, s.vehicle_float
    dt = t - vf[v, ACCOUNTED_UNTIL]
    if dt <= 0.0:
        return
    vf[v, ACCOUNTED_UNTIL] = t
    if vi[v, STATE] == PARKED:
        out[m.PARKED_VEHICLE_HOURS] += dt / 60.0
        out[m.PARKING_COST] += fee[vi[v, ZONE]] * dt / 60.0
        if vi[v, PARKED_STAMP] != hour:
            vi[v, PARKED_STAMP] = hour
            out[m.N_PARKED_VEHICLES] += 1
        return
    km = vf[v, LEG_KM] * dt / (vf[v, LEG_END] - vf[v, LEG_START])
    out[m.VEHICLE_TIME_COST] += vehicle_cost * dt
    if vi[v, LEG] == LEG_SERVICE:
        out[m.OCCUPIED_KM] += km
        out[m.IN_SERVICE_VEHICLE_HOURS] += dt / 60.0
    else:
        out[m.EMPTY_KM] += km
        out[m.EMPTY_VEHICLE_HOURS] += dt / 60.0
        if vi[v, EMPTY_STAMP] != hour:
            vi[v, EMPTY_STAMP] = hour
            out[m.N_EMPTY_VEHICLES] += 1


@_jit
def _book_wait(since, t, vot, stamp, hour, out):
    """Book a client's wait from ``since`` to ``t``; returns the client's new stamp."""
    dt = t - since
    if dt <= 0.0:
        return stamp
    out[m.WAIT_COST] += vot * dt / 60.0
    if stamp != hour:
        out[m.N_WAITING_CLIENTS] += 1
    return hour


# ---------------------------------------------------------------- legs
@_jit
def _start_leg(s, v, kind, state, origin, destination, t, duration, km):
    vi, vf = s.vehicle_int, s.vehicle_float
    vi[v, LEG] = kind
    vi[v, STATE] = state
    vi[v, LEG_ORIGIN] = origin
    vi[v, ZONE] = destination
    vf[v, LEG_START] = t
    vf[v, LEG_END] = t + duration
    vf[v, LEG_KM] = km
    vf[v, ACCOUNTED_UNTIL] = t
    _heap_push(s, t + duration, v)


@_jit
def _park(s, v, z, t):
    s.vehicle_int[v, LEG] = LEG_NONE
    s.vehicle_int[v, STATE] = PARKED
    s.vehicle_int[v, ZONE] = z
    s.vehicle_float[v, ACCOUNTED_UNTIL] = t
    _push_parked(s, v, z)


@_jit
def _settle(s, v, z, t, hd, tte, dist, spaces, order_from, out):
    """An idle vehicle at zone z parks there, or cruises to the nearest zone with a space."""
    if _free_spaces(s, spaces, z) > 0:
        _park(s, v, z, t)
        return
    for k in range(len(spaces)):
        target = order_from[hd, z, k]
        if _free_spaces(s, spaces, target) > 0:
            s.zone_int[target, RESERVED] += 1
            _start_leg(
                s, v, LEG_CRUISE, CRUISING, z, target, t, tte[hd, z, target], dist[z, target]
            )
            _add_moving(s, v, target)
            out[m.CRUISES] += 1
            return
    raise RuntimeError("no free parking space anywhere: total spaces must be >= fleet size")


@_jit
def _relocate(s, v, z, destination, t, hd, tte, dist, spaces, order_from, out, relocations):
    if destination == z:
        _settle(s, v, z, t, hd, tte, dist, spaces, order_from, out)
        return
    _start_leg(
        s,
        v,
        LEG_RELOCATE,
        RELOCATING,
        z,
        destination,
        t,
        tte[hd, z, destination],
        dist[z, destination],
    )
    _add_moving(s, v, destination)
    out[m.RELOCATIONS] += 1
    relocations[z, destination] += 1


@_jit
def _assign(s, v, request_time, vot, origin, destination, accounted_until, stamp, pickup_time):
    vi, vf = s.vehicle_int, s.vehicle_float
    vf[v, CLIENT_REQUEST_TIME] = request_time
    vf[v, CLIENT_VOT] = vot
    vi[v, CLIENT_ORIGIN] = origin
    vi[v, CLIENT_DESTINATION] = destination
    vf[v, CLIENT_ACCOUNTED_UNTIL] = accounted_until
    vi[v, CLIENT_STAMP] = stamp
    vf[v, CLIENT_PICKUP_TIME] = pickup_time


# ---------------------------------------------------------------- the queue
@_jit
def _append_to_zone(s, o, j):
    """Queue row j becomes the newest client of zone o's queue."""
    qi, zi = s.queue_int, s.zone_int
    qi[j, Q_NEXT] = -1
    if zi[o, QZ_LEN] == 0:
        zi[o, QZ_HEAD] = j
    else:
        qi[zi[o, QZ_TAIL], Q_NEXT] = j
    zi[o, QZ_TAIL] = j
    zi[o, QZ_LEN] += 1


@_jit
def _enqueue(s, t, vot, o, d):
    """Append a client to the ring and to the queue of their origin zone."""
    qf, qi = s.queue_float, s.queue_int
    j = (s.counters[QUEUE_HEAD] + s.counters[QUEUE_LEN]) % len(qf)
    qf[j, Q_REQUEST_TIME] = t
    qf[j, Q_VOT] = vot
    qf[j, Q_ACCOUNTED_UNTIL] = t
    qi[j, Q_ORIGIN] = o
    qi[j, Q_DESTINATION] = d
    qi[j, Q_STAMP] = -1
    qi[j, Q_ALIVE] = 1
    s.counters[QUEUE_LEN] += 1
    s.counters[QUEUE_ALIVE] += 1
    _append_to_zone(s, o, j)


@_jit
def _dequeue(s, o):
    """Take the oldest queued client of zone o; returns their row (valid until the hour ends)."""
    qi, zi = s.queue_int, s.zone_int
    j = zi[o, QZ_HEAD]
    zi[o, QZ_HEAD] = qi[j, Q_NEXT]
    zi[o, QZ_LEN] -= 1
    qi[j, Q_ALIVE] = 0
    s.counters[QUEUE_ALIVE] -= 1
    # the ring's head is always a queued client: step over the ones served out of turn
    capacity = len(qi)
    while s.counters[QUEUE_LEN] > 0 and qi[s.counters[QUEUE_HEAD], Q_ALIVE] == 0:
        s.counters[QUEUE_HEAD] = (s.counters[QUEUE_HEAD] + 1) % capacity
        s.counters[QUEUE_LEN] -= 1
    return j


@_jit
def _oldest_in_reach(s, z, hd, tte, order_from, max_pickup, zone_only):
    """The origin zone of the oldest queued client a vehicle free in zone z reaches, or -1."""
    if s.counters[QUEUE_ALIVE] == 0:
        return -1
    qi, zi = s.queue_int, s.zone_int
    if zone_only:  # only its own zone's clients
        return z if zi[z, QZ_LEN] > 0 and tte[hd, z, z] <= max_pickup else -1
    head = s.counters[QUEUE_HEAD]
    if max_pickup == _INF:
        return qi[head, Q_ORIGIN]  # every client is in reach: the oldest of all
    capacity = len(qi)
    best = -1
    best_age = capacity
    for k in range(len(zi)):
        o = order_from[hd, z, k]
        if tte[hd, z, o] > max_pickup:
            break  # every later zone is at least this far
        if zi[o, QZ_LEN] > 0:
            age = (zi[o, QZ_HEAD] - head) % capacity  # rows since the ring's head: arrival order
            if age < best_age:
                best_age = age
                best = o
    return best


@_jit
def _serve_queued(s, v, z, o, t, hd, hour, tte, dist, out):
    """Vehicle v, free in zone z, picks up the oldest queued client of zone o."""
    qf, qi = s.queue_float, s.queue_int
    j = _dequeue(s, o)
    stamp = _book_wait(qf[j, Q_ACCOUNTED_UNTIL], t, qf[j, Q_VOT], qi[j, Q_STAMP], hour, out)
    duration = tte[hd, z, o]
    _assign(
        s, v, qf[j, Q_REQUEST_TIME], qf[j, Q_VOT], o, qi[j, Q_DESTINATION], t, stamp,
        t + duration,
    )  # fmt: skip
    _start_leg(s, v, LEG_PICKUP, TO_PICKUP, z, o, t, duration, dist[z, o])


@_jit
def _route(s, z, route_dest, route_cdf, uniforms):
    """Where a vehicle freed in zone z drives: its zone's destination, or a draw."""
    destination = route_dest[z]
    if destination >= 0:
        return destination
    k = s.counters[DRAWS]
    s.counters[DRAWS] = k + 1
    u = uniforms[k]
    row = route_cdf[z]
    for j in range(len(row)):
        if u < row[j]:
            return j
    return len(row) - 1  # unreachable: the caller sets each row's end to 1


# ---------------------------------------------------------------- events
@_jit
def _on_leg_end(
    s, v, t, hd, hour, tt, tte, dist, spaces, fee, vehicle_cost, fare, order_from, route_dest,
    route_cdf, uniforms, max_pickup, zone_only, out, wait_buf, relocations,
):  # fmt: skip
    vi, vf = s.vehicle_int, s.vehicle_float
    _book_vehicle(s, v, t, fee, vehicle_cost, hour, out)
    kind = vi[v, LEG]
    z = vi[v, ZONE]
    if kind == LEG_RELOCATE or kind == LEG_CRUISE:
        if vi[v, STATE] == TO_PICKUP:
            # assigned while moving: the pick-up time was fixed at assignment
            o = vi[v, CLIENT_ORIGIN]
            pickup = vf[v, CLIENT_PICKUP_TIME]
            _start_leg(s, v, LEG_PICKUP, TO_PICKUP, z, o, t, pickup - t, dist[z, o])
            return
        _remove_moving(s, v, z)
        if kind == LEG_CRUISE:
            s.zone_int[z, RESERVED] -= 1
        o = _oldest_in_reach(s, z, hd, tte, order_from, max_pickup, zone_only)
        if o >= 0:  # free again where a queued client is in reach
            _serve_queued(s, v, z, o, t, hd, hour, tte, dist, out)
        elif kind == LEG_CRUISE:
            _park(s, v, z, t)
        else:
            _settle(s, v, z, t, hd, tte, dist, spaces, order_from, out)
    elif kind == LEG_PICKUP:
        wait = t - vf[v, CLIENT_REQUEST_TIME]
        wait_buf[int(out[m.SERVED])] = wait
        out[m.SERVED] += 1
        out[m.WAIT_SUM_MIN] += wait
        vi[v, CLIENT_STAMP] = _book_wait(
            vf[v, CLIENT_ACCOUNTED_UNTIL], t, vf[v, CLIENT_VOT], vi[v, CLIENT_STAMP], hour, out
        )
        d = vi[v, CLIENT_DESTINATION]
        out[m.REVENUE] += fare[hd, z, d]
        _start_leg(s, v, LEG_SERVICE, IN_SERVICE, z, d, t, tt[hd, z, d], dist[z, d])
    else:  # dropped off, free in zone z
        o = _oldest_in_reach(s, z, hd, tte, order_from, max_pickup, zone_only)
        if o >= 0:
            _serve_queued(s, v, z, o, t, hd, hour, tte, dist, out)
        else:
            destination = _route(s, z, route_dest, route_cdf, uniforms)
            _relocate(s, v, z, destination, t, hd, tte, dist, spaces, order_from, out, relocations)


@_jit
def _on_request(
    s, t, o, d, vot, hd, hour, tte, dist, fee, vehicle_cost, order_to, max_pickup, zone_only,
    out,
):  # fmt: skip
    best_eta = _INF
    best_vehicle = -1
    best_zone = -1
    for k in range(len(fee)):
        z = order_to[hd, o, k]
        if zone_only and z != o:
            continue  # zone matching: only the origin zone's own vehicles
        base = tte[hd, z, o]
        if base >= best_eta or base > max_pickup:
            break  # every later zone is at least this far
        if s.zone_int[z, N_PARKED] > 0:
            best_eta = base
            best_zone = z
            best_vehicle = -1  # a parked vehicle; moving ones to z cannot be nearer
            continue
        for i in range(s.zone_int[z, N_MOVING]):
            v = s.moving[z, i]
            eta = s.vehicle_float[v, LEG_END] - t + base
            if eta < best_eta and eta <= max_pickup:
                best_eta = eta
                best_vehicle = v
                best_zone = z
    if best_zone < 0:
        _enqueue(s, t, vot, o, d)
        return
    if best_vehicle < 0:
        v = _pop_parked(s, best_zone)
        _book_vehicle(s, v, t, fee, vehicle_cost, hour, out)
        _assign(s, v, t, vot, o, d, t, -1, t + best_eta)
        _start_leg(s, v, LEG_PICKUP, TO_PICKUP, best_zone, o, t, best_eta, dist[best_zone, o])
        return
    v = best_vehicle
    _remove_moving(s, v, best_zone)
    if s.vehicle_int[v, LEG] == LEG_CRUISE:
        s.zone_int[best_zone, RESERVED] -= 1
    _assign(s, v, t, vot, o, d, t, -1, t + best_eta)
    s.vehicle_int[v, STATE] = TO_PICKUP


@_jit
def _abandon_queue_head(s, t, hour, out):
    """The oldest queued client gives up; every client has the same patience, so the oldest
    of all is the one whose patience ends first, and the head of their zone's queue."""
    qf, qi = s.queue_float, s.queue_int
    j = _dequeue(s, qi[s.counters[QUEUE_HEAD], Q_ORIGIN])
    _book_wait(qf[j, Q_ACCOUNTED_UNTIL], t, qf[j, Q_VOT], qi[j, Q_STAMP], hour, out)
    out[m.ABANDONED] += 1


@_jit
def _close_step(s, t_end, hour, fee, vehicle_cost, lose_at_step_end, out):
    """Book every vehicle and waiting client up to the step's end and finish the metrics."""
    vi, vf = s.vehicle_int, s.vehicle_float
    if lose_at_step_end:  # every client still queued requested in this step: they are lost
        while s.counters[QUEUE_ALIVE] > 0:
            _abandon_queue_head(s, t_end, hour, out)
    waiting = 0
    for v in range(len(vi)):
        _book_vehicle(s, v, t_end, fee, vehicle_cost, hour, out)
        if vi[v, STATE] == TO_PICKUP:
            waiting += 1
            vi[v, CLIENT_STAMP] = _book_wait(
                vf[v, CLIENT_ACCOUNTED_UNTIL],
                t_end,
                vf[v, CLIENT_VOT],
                vi[v, CLIENT_STAMP],
                hour,
                out,
            )
            vf[v, CLIENT_ACCOUNTED_UNTIL] = t_end
    # book the queued clients and compact the ring, rebuilding the zones' queues in order
    qf, qi, zi = s.queue_float, s.queue_int, s.zone_int
    capacity = len(qf)
    head = s.counters[QUEUE_HEAD]
    for z in range(len(zi)):
        zi[z, QZ_LEN] = 0
    kept = 0
    for i in range(s.counters[QUEUE_LEN]):
        j = (head + i) % capacity
        if qi[j, Q_ALIVE] == 0:
            continue
        qi[j, Q_STAMP] = _book_wait(
            qf[j, Q_ACCOUNTED_UNTIL], t_end, qf[j, Q_VOT], qi[j, Q_STAMP], hour, out
        )
        qf[j, Q_ACCOUNTED_UNTIL] = t_end
        k = (head + kept) % capacity  # never ahead of j: the copy overwrites no queued client
        if k != j:
            for c in range(3):
                qf[k, c] = qf[j, c]
            for c in range(N_QUEUE_INT):
                qi[k, c] = qi[j, c]
            qi[j, Q_ALIVE] = 0
        _append_to_zone(s, qi[k, Q_ORIGIN], k)
        kept += 1
    s.counters[QUEUE_LEN] = kept
    queued = s.counters[QUEUE_ALIVE]
    out[m.QUEUED_AT_END] = queued
    out[m.WAITING_AT_END] = waiting + queued


# ---------------------------------------------------------------- one step
@njit(cache=True, _nrt=False)
def advance_step(
    s,
    t_start,
    t_end,
    step,
    hour_of_day,
    route_dest,
    route_cdf,
    uniforms,
    rebalance,
    request_time,
    request_origin,
    request_destination,
    request_vot,
    tt,
    tte,
    dist,
    spaces,
    fee,
    vehicle_cost,
    fare,
    order_to,
    order_from,
    max_wait,
    max_pickup,
    zone_only,
    lose_at_step_end,
    out,
    wait_buf,
    relocations,
):
    """Advance the state from ``t_start`` to ``t_end`` under one step's decisions.

    ``step`` is the step's index (it stamps the clients and vehicles counted in the step) and
    ``hour_of_day`` the hour the step lies in (it picks the travel times and fares).
    ``route_dest``, ``route_cdf`` and ``uniforms`` route the vehicles freed during the step
    (see the rules above; ``uniforms`` must hold one draw per possible drop-off), and
    ``rebalance[i, j]`` parked vehicles move from zone i to zone j at its start (the caller
    checks that zone i holds them). ``request_*`` are the step's new requests sorted by time.
    ``out`` receives the step's metrics (slots in `savmarl.sim.metrics`), ``wait_buf[:served]``
    the full waits of the clients picked up, so it must hold one slot per possible pick-up, and
    ``relocations[i, j]`` the relocation legs started from zone i to zone j. The caller
    guarantees the queue can take every new request.
    """
    out[:] = 0.0
    out[m.STEP_HOURS] = (t_end - t_start) / 60.0
    relocations[:, :] = 0
    hd = hour_of_day
    hour = step
    n = len(fee)
    out[m.REQUESTS] = len(request_time)
    s.counters[DRAWS] = 0
    for i in range(n):
        for j in range(n):
            for _ in range(rebalance[i, j] if j != i else 0):
                v = _pop_parked(s, i)
                _book_vehicle(s, v, t_start, fee, vehicle_cost, hour, out)
                _relocate(s, v, i, j, t_start, hd, tte, dist, spaces, order_from, out, relocations)
    if s.counters[QUEUE_ALIVE] > 0:
        # the hour's travel times may bring queued clients into a parked vehicle's reach
        for z in range(n):
            while s.zone_int[z, N_PARKED] > 0:
                o = _oldest_in_reach(s, z, hd, tte, order_from, max_pickup, zone_only)
                if o < 0:
                    break
                v = _pop_parked(s, z)
                _book_vehicle(s, v, t_start, fee, vehicle_cost, hour, out)
                _serve_queued(s, v, z, o, t_start, hd, hour, tte, dist, out)
    next_request = 0
    n_requests = len(request_time)
    while True:
        t_vehicle = s.heap_time[0] if s.counters[HEAP_SIZE] > 0 else _INF
        t_abandon = _INF
        if s.counters[QUEUE_ALIVE] > 0:
            t_abandon = s.queue_float[s.counters[QUEUE_HEAD], Q_REQUEST_TIME] + max_wait
        t_request = request_time[next_request] if next_request < n_requests else _INF
        if t_vehicle <= t_abandon and t_vehicle <= t_request:
            if t_vehicle >= t_end:
                break
            v = _heap_pop(s)
            _on_leg_end(
                s,
                v,
                t_vehicle,
                hd,
                hour,
                tt,
                tte,
                dist,
                spaces,
                fee,
                vehicle_cost,
                fare,
                order_from,
                route_dest,
                route_cdf,
                uniforms,
                max_pickup,
                zone_only,
                out,
                wait_buf,
                relocations,
            )
        elif t_abandon <= t_request:
            if t_abandon >= t_end:
                break
            _abandon_queue_head(s, t_abandon, hour, out)
        else:
            if t_request >= t_end:
                break
            _on_request(
                s,
                t_request,
                request_origin[next_request],
                request_destination[next_request],
                request_vot[next_request],
                hd,
                hour,
                tte,
                dist,
                fee,
                vehicle_cost,
                order_to,
                max_pickup,
                zone_only,
                out,
            )
            next_request += 1
    _close_step(s, t_end, hour, fee, vehicle_cost, lose_at_step_end, out)
