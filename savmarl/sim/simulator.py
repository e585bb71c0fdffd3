"""`Simulator`: one scenario's fleet, advanced a decision step at a time (an hour by default)
under per-zone decisions."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from savmarl.errors import ConfigError
from savmarl.scenario import HOURS_PER_DAY, HOURS_PER_WEEK, Scenario
from savmarl.sim import metrics as m
from savmarl.sim.demand import Requests, StepBlocks, sample_hours
from savmarl.sim.kernel import advance_step
from savmarl.sim.state import (
    CLIENT_ORIGIN,
    IN_SERVICE,
    LEG_END,
    N_PARKED,
    Q_ALIVE,
    Q_ORIGIN,
    QUEUE_ALIVE,
    QUEUE_HEAD,
    QUEUE_LEN,
    QZ_LEN,
    RESERVED,
    STATE_NAMES,
    TO_PICKUP,
    SimState,
    initial_state,
    with_queue_capacity,
)
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import MATCHINGS, PATIENCES

_NO_DRAWS = np.zeros(0)


# The scenario's arrays the kernel reads. numba compiles one kernel per signature and types a
# read-only array apart from a writable one: the kernel always gets them read-only, so one
# compiled kernel serves every scenario, whether validated (read-only) or unpickled (writable).
_KERNEL_INPUTS = ("_tt", "_tte", "_dist", "_spaces", "_fee", "_fare")


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only, C-contiguous view of ``array`` (no copy where it is contiguous already)."""
    view = np.ascontiguousarray(array).view()
    view.setflags(write=False)
    return view


def _p95(values: np.ndarray) -> float:
    """The 95th percentile by linear interpolation (numpy's default method), by partial sort.

    Equal to ``np.percentile(values, 95)`` up to float rounding; 0 for no values.
    """
    if len(values) == 0:
        return 0.0
    position = 0.95 * (len(values) - 1)
    low = int(position)
    high = min(low + 1, len(values) - 1)
    part = np.partition(values, (low, high))
    return float(part[low] + (position - low) * (part[high] - part[low]))


class Simulator:
    """Event-driven SAV fleet simulator in continuous time (minutes), decided every step.

    Call `reset` to start an episode, then `step` once per decision step (``step_minutes``,
    an hour by default) with the step's routing (where the vehicles freed in each zone drive)
    and, optionally, its rebalancing (how many parked vehicles move from zone to zone at the
    step's start). Randomness comes only from the generator made in `reset`: one child stream
    of it draws the clients, another the routing draws, so the same seed gives the same
    clients whatever the decisions, and whatever the step length.

    ``matching`` (`savmarl.vocabulary.MATCHINGS`): ``"radius"``, the nearest vehicle within the
    scenario's pick-up radius from any zone; ``"zone"``, only vehicles of the client's own
    zone. ``patience`` (`savmarl.vocabulary.PATIENCES`): ``"scenario"``, a client gives up
    after the scenario's ``max_wait_min`` unassigned; ``"step"``, a client still unassigned at
    the end of the step they requested in is lost.

    Example::

        sim = Simulator(get_builtin("atlanta21"))
        sim.reset(seed=0)
        metrics = sim.step(np.arange(sim.n_zones))  # freed vehicles stay where they are
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        start_hour: int = 0,
        step_minutes: int = 60,
        matching: str = "radius",
        patience: str = "scenario",
    ) -> None:
        hours = f"an integer hour of week in 0..{HOURS_PER_WEEK - 1}"
        check_integer("start_hour", start_hour, 0, HOURS_PER_WEEK - 1, expected=hours)
        check_integer(
            "step_minutes", step_minutes, 1, 60, expected="a whole number of minutes dividing 60"
        )
        if 60 % step_minutes:
            raise ConfigError("step_minutes", step_minutes, "a whole number of minutes dividing 60")
        check_choice("matching", matching, MATCHINGS)
        check_choice("patience", patience, PATIENCES)
        self.scenario = scenario
        self.start_hour = int(start_hour)
        self.step_minutes = int(step_minutes)
        """Minutes simulated by each `step`; a whole number dividing 60."""
        self.matching = matching
        self.patience = patience
        self._zone_only = matching == "zone"
        self._lose_at_step_end = patience == "step"
        self._steps_per_hour = 60 // self.step_minutes
        tt = _read_only(scenario.travel_time_min)
        empty = scenario.empty_travel_time_min
        tte = tt if empty is None else _read_only(empty)
        self._tt = tt
        self._tte = tte
        self._dist = _read_only(scenario.distance_km)
        self._spaces = _read_only(scenario.parking_spaces)
        self._fee = _read_only(scenario.parking_fee_per_hour)
        n = scenario.n_zones
        fares = scenario.fare_per_trip
        self._fare = _read_only(np.zeros((HOURS_PER_DAY, n, n)) if fares is None else fares)
        self._vehicle_cost = float(scenario.vehicle_cost_per_min)
        # zones by empty travel time to each origin (matching) and from each zone (parking)
        self._order_to = np.ascontiguousarray(
            np.argsort(tte.transpose(0, 2, 1), axis=2, kind="stable")
        )
        self._order_from = np.ascontiguousarray(np.argsort(tte, axis=2, kind="stable"))
        self._out = np.zeros(m.N_SLOTS)
        self._no_cdf = np.zeros((n, n))  # the routing CDF of a fixed destination per zone
        self._no_moves = np.zeros((n, n), np.int64)
        self.state: SimState | None = None
        self.demand_rng: np.random.Generator | None = None
        self.decision_rng: np.random.Generator | None = None
        self.step_index = 0
        """Steps simulated since the episode started: the index of the coming step."""
        self.last_requests: Requests | None = None
        self.last_relocations = np.zeros((n, n), np.int64)
        """(n, n) relocation legs the last step started from zone i to zone j: its decided
        rebalancing and the freed vehicles routed elsewhere (parking searches excluded)."""
        self.totals = dict.fromkeys(("requests", "served", "abandoned"), 0)
        self._days: dict[int, Sequence[Requests]] = {}  # drawn days' steps, by episode day

    @property
    def n_zones(self) -> int:
        """Number of zones."""
        return self.scenario.n_zones

    @property
    def hour(self) -> int:
        """Steps simulated since the episode started (`step_index`; hours at 60-minute
        steps)."""
        return self.step_index

    @property
    def steps_per_hour(self) -> int:
        """Decision steps in an hour."""
        return self._steps_per_hour

    @property
    def hour_of_week(self) -> int:
        """Hour of week in which the coming step lies."""
        return (self.start_hour + self.step_index // self._steps_per_hour) % HOURS_PER_WEEK

    @property
    def hour_of_day(self) -> int:
        """Hour of day in which the coming step lies."""
        return self.hour_of_week % HOURS_PER_DAY

    @property
    def time_min(self) -> float:
        """Simulated minutes since the episode started."""
        return float(self.step_minutes * self.step_index)

    def reset(self, seed: int | None = None, *, rng: np.random.Generator | None = None) -> None:
        """Start a new episode: every vehicle parked at its initial zone, no clients.

        Pass ``seed``, or a generator ``rng`` owned by the caller (an env's ``np_random``);
        the clients are drawn from a child stream spawned from it, the routing draws from a
        second one.
        """
        if rng is None:
            rng = np.random.default_rng(seed)
        self.demand_rng, self.decision_rng = rng.spawn(2)
        self.state = initial_state(np.asarray(self.scenario.initial_vehicles))
        self.step_index = 0
        self.last_requests = None
        self.last_relocations = np.zeros_like(self.last_relocations)
        self.totals = dict.fromkeys(("requests", "served", "abandoned"), 0)
        self._days = {}

    def sample_requests(self) -> Requests:
        """The next step's clients from the demand stream.

        Clients are drawn a day at a time, in blocks starting at episode hours 0, 24, 48, ...,
        then split into steps by their times, so which clients arrive depends only on the seed,
        whatever the step length.
        """
        per_day = HOURS_PER_DAY * self._steps_per_hour
        day = self._days.get(self.step_index // per_day)
        if day is not None:  # drawn already: the common case, kept cheap at short steps
            return day[self.step_index % per_day]
        return self.upcoming_requests(1)[0]

    def upcoming_requests(self, steps: int) -> list[Requests]:
        """The clients of the next ``steps`` steps, the coming one first.

        These are exactly the clients `step` will then simulate: day blocks are drawn in order,
        whatever is asked when, so looking ahead never changes which clients arrive. This is
        what a perfect-information oracle reads; a deployable policy must not.
        """
        if self.demand_rng is None:
            raise RuntimeError("call reset() before sampling requests")
        check_integer("steps", steps, 1)
        per_day = HOURS_PER_DAY * self._steps_per_hour
        first, last = self.step_index // per_day, (self.step_index + steps - 1) // per_day
        for day in list(self._days):
            if day < first:
                del self._days[day]  # the past is never asked for again
        for day in range(max(self._days, default=first - 1) + 1, last + 1):
            start = day * HOURS_PER_DAY
            of_week = (self.start_hour + start + np.arange(HOURS_PER_DAY)) % HOURS_PER_WEEK
            hours = sample_hours(
                self.demand_rng,
                self.scenario.demand_per_hour[of_week],
                60.0 * start,
                self.scenario.value_of_time,
            )
            if self.step_minutes == 60:
                self._days[day] = hours
            else:
                self._days[day] = StepBlocks.of(hours, 60.0 * start, self.step_minutes)
        return [
            self._days[k // per_day][k % per_day]
            for k in range(self.step_index, self.step_index + steps)
        ]

    def step(
        self,
        route: np.ndarray,
        requests: Requests | None = None,
        *,
        rebalance: np.ndarray | None = None,
    ) -> m.HourMetrics:
        """Simulate one step under its routing and rebalancing; returns the step's metrics.

        ``route`` says where each vehicle freed in zone i during the step (a drop-off with no
        queued client in reach) drives: an (n,) array of destination zones, or an (n, n)
        routing matrix whose row i gives the probability of each destination; each freed
        vehicle draws its destination independently from the simulator's decision stream.
        ``rebalance[i, j]`` (an (n, n) integer matrix; default none) is how many of the
        vehicles parked in zone i leave for zone j at the hour's start; row i may move at most
        the vehicles parked there. Parked vehicles move only through ``rebalance``
        (`parked_moves` gives the study's "every parked vehicle follows its zone's decision").

        ``requests`` replaces the sampled clients (for replaying traces and for tests); they
        must fall inside the step.
        """
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        route_dest, route_cdf = self._routing(route)
        moves = self._rebalancing(rebalance)
        t_start = self.time_min
        t_end = t_start + self.step_minutes
        if requests is None:
            requests = self.sample_requests()
        elif len(requests.time) and (requests.time[0] < t_start or requests.time[-1] >= t_end):
            raise ConfigError("requests.time", requests.time, f"times in [{t_start}, {t_end})")
        self._ensure_queue_capacity(len(requests.time))
        state = self.state
        fleet = self.scenario.fleet_size
        pickups = int(state.counters[QUEUE_ALIVE]) + len(requests.time) + fleet
        wait_buf = np.empty(pickups)
        # one draw per possible drop-off: the vehicles in service now, and every pick-up
        stochastic = bool((route_dest < 0).any())
        if stochastic and self.decision_rng is None:
            raise ConfigError("route", "a routing matrix", "fixed destinations in a fork")
        uniforms = self.decision_rng.random(pickups + fleet) if stochastic else _NO_DRAWS
        advance_step(
            state,
            t_start,
            t_end,
            self.step_index,
            self.hour_of_day,
            route_dest,
            route_cdf,
            uniforms,
            moves,
            requests.time,
            requests.origin,
            requests.destination,
            requests.value_of_time,
            self._tt,
            self._tte,
            self._dist,
            self._spaces,
            self._fee,
            self._vehicle_cost,
            self._fare,
            self._order_to,
            self._order_from,
            float(self.scenario.max_wait_min),
            float(self.scenario.max_pickup_min),
            self._zone_only,
            self._lose_at_step_end,
            self._out,
            wait_buf,
            self.last_relocations,
        )
        self._out[m.WAIT_P95_MIN] = _p95(wait_buf[: int(self._out[m.SERVED])])
        metrics = m.hour_metrics(
            self._out, self.step_index, self.hour_of_week, fleet, self.scenario.energy_cost_per_km
        )
        self.step_index += 1
        self.last_requests = requests
        self.totals["requests"] += metrics.requests
        self.totals["served"] += metrics.served
        self.totals["abandoned"] += metrics.abandoned
        return metrics

    def __setstate__(self, state: dict) -> None:
        # an unpickled or deep-copied array is writable: read-only again, for the one kernel
        self.__dict__.update(state)
        for name in _KERNEL_INPUTS:
            setattr(self, name, _read_only(getattr(self, name)))

    def fork(self) -> Simulator:
        """A copy of this simulation's state that owns no generator: for what-if rollouts.

        Step it with explicit ``requests`` and a fixed destination per zone; it can draw
        neither clients nor routing, so it never touches this simulation's streams.
        """
        if self.state is None:
            raise RuntimeError("call reset() before fork()")
        twin = copy.copy(self)
        twin.state = SimState(*(array.copy() for array in self.state))
        twin._out = np.zeros_like(self._out)
        twin.last_relocations = self.last_relocations.copy()
        twin.demand_rng = twin.decision_rng = None
        twin.totals = dict(self.totals)
        twin._days = {}
        return twin

    def _routing(self, route: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each zone's fixed destination (-1: drawn) and the routing's row-wise CDF."""
        n = self.n_zones
        route = np.asarray(route)
        if route.shape == (n,):
            if not np.issubdtype(route.dtype, np.integer):
                raise ConfigError("route", route, f"{n} integer zone indices")
            if route.min() < 0 or route.max() >= n:  # one pass each; the first bad one named
                bad = np.flatnonzero((route < 0) | (route >= n))
                raise ConfigError(f"route[{bad[0]}]", int(route[bad[0]]), f"a zone in 0..{n - 1}")
            return np.ascontiguousarray(route, dtype=np.int64), self._no_cdf
        if route.shape != (n, n) or not np.issubdtype(route.dtype, np.floating):
            raise ConfigError(
                "route", route, f"{n} destination zones, or an ({n}, {n}) matrix of probabilities"
            )
        # checked row by row in one pass: the first bad row is named, as a loop would
        unusable = ~np.isfinite(route).all(axis=1) | (np.nan_to_num(route).min(axis=1) < 0)
        unsummed = np.abs(route.sum(axis=1) - 1.0) > 1e-6
        bad = np.flatnonzero(unusable | unsummed)
        if bad.size:
            i = int(bad[0])
            expected = "finite probabilities >= 0" if unusable[i] else "probabilities summing to 1"
            raise ConfigError(f"route[{i}]", route[i], expected)
        positive = route > 0
        single = positive.sum(axis=1) == 1
        route_dest = np.where(single, positive.argmax(axis=1), -1).astype(np.int64)
        cdf = np.cumsum(route, axis=1)
        last = n - 1 - np.argmax(positive[:, ::-1], axis=1)
        cdf[np.arange(n)[None, :] >= last[:, None]] = 1.0  # a draw never lands past the last
        return route_dest, np.ascontiguousarray(cdf)

    def _rebalancing(self, rebalance: np.ndarray | None) -> np.ndarray:
        """The step-start moves as an (n, n) int64 matrix, checked against the parked vehicles."""
        n = self.n_zones
        if rebalance is None:
            return self._no_moves
        moves = np.asarray(rebalance)
        if moves.shape != (n, n) or not np.issubdtype(moves.dtype, np.integer):
            raise ConfigError("rebalance", moves, f"an ({n}, {n}) integer matrix of counts")
        parked = self.parked_per_zone()
        negative = (moves < 0).any(axis=1)
        leaving = moves.sum(axis=1) - np.diagonal(moves)
        bad = np.flatnonzero(negative | (leaving > parked))
        if bad.size:
            i = int(bad[0])
            if negative[i]:
                raise ConfigError(f"rebalance[{i}]", moves[i], "counts >= 0")
            raise ConfigError(
                f"rebalance[{i}]", moves[i],
                f"at most the {parked[i]} vehicles parked in zone {i} leaving it",
            )  # fmt: skip
        return np.ascontiguousarray(moves, dtype=np.int64)

    def parked_moves(self, destinations: np.ndarray) -> np.ndarray:
        """The rebalancing in which every parked vehicle leaves for its zone's destination.

        This is the study's reading, in which a zone's decision moves all its free vehicles;
        ``sim.step(d, rebalance=sim.parked_moves(d))`` replays it.
        """
        n = self.n_zones
        destinations = np.asarray(destinations, dtype=np.int64)
        moves = np.zeros((n, n), np.int64)
        zones = np.arange(n)
        leaving = destinations != zones
        moves[zones[leaving], destinations[leaving]] = self.parked_per_zone()[leaving]
        return moves

    def _ensure_queue_capacity(self, new_requests: int) -> None:
        state = self.state
        needed = int(state.counters[QUEUE_LEN]) + new_requests
        capacity = len(state.queue_float)
        if needed > capacity:
            self.state = with_queue_capacity(state, max(needed, 2 * capacity))

    # ------------------------------------------------------------------ views of the state
    def vehicles_by_state(self) -> dict[str, int]:
        """How many vehicles are in each state now."""
        counts = np.bincount(self.state.vehicle_state, minlength=len(STATE_NAMES))
        return {name: int(count) for name, count in zip(STATE_NAMES, counts, strict=True)}

    def vehicles_per_zone(self) -> np.ndarray:
        """Vehicles in each zone, busy or not: parked there or on a leg ending there (n,)."""
        return np.bincount(self.state.vehicle_zone, minlength=self.n_zones)

    def parked_per_zone(self) -> np.ndarray:
        """Vehicles parked in each zone now (n,)."""
        return self.state.zone_int[:, N_PARKED].copy()

    def free_parking(self) -> np.ndarray:
        """Free spaces per zone: spaces minus parked vehicles minus reservations (n,)."""
        zone_int = self.state.zone_int
        return self.scenario.parking_spaces - zone_int[:, N_PARKED] - zone_int[:, RESERVED]

    def movable_vehicles(self, parked: bool = True) -> np.ndarray:
        """Per zone, the vehicles the next step's decision could move (n,).

        Those due to drop a client there within the next step, plus (``parked``) those parked
        there now.
        """
        s = self.state
        step_end = self.time_min + self.step_minutes
        due = (s.vehicle_state == IN_SERVICE) & (s.vehicle_float[:, LEG_END] < step_end)
        dropping = np.bincount(s.vehicle_zone[due], minlength=self.n_zones)
        return self.parked_per_zone() + dropping if parked else dropping

    def vehicles_per_zone_and_state(self) -> np.ndarray:
        """(n, 5) vehicles by zone (where parked, or where the leg ends) and state."""
        s = self.state
        cells = s.vehicle_zone * len(STATE_NAMES) + s.vehicle_state
        counts = np.bincount(cells, minlength=self.n_zones * len(STATE_NAMES))
        return counts.reshape(self.n_zones, len(STATE_NAMES))

    def waiting_per_zone(self) -> np.ndarray:
        """(n,) clients waiting for pick-up now, by origin zone."""
        s = self.state
        capacity = len(s.queue_int)
        rows = (s.counters[QUEUE_HEAD] + np.arange(s.counters[QUEUE_LEN])) % capacity
        queued = rows[s.queue_int[rows, Q_ALIVE] == 1]
        en_route = s.vehicle_state == TO_PICKUP
        origins = np.concatenate(
            [s.queue_int[queued, Q_ORIGIN], s.vehicle_int[en_route, CLIENT_ORIGIN]]
        )
        return np.bincount(origins, minlength=self.n_zones)

    def queued_per_zone(self) -> np.ndarray:
        """(n,) clients queued unassigned now, by origin zone."""
        return self.state.zone_int[:, QZ_LEN].copy()

    def queued_clients(self) -> int:
        """Clients waiting unassigned now."""
        return int(self.state.counters[QUEUE_ALIVE])

    def waiting_clients(self) -> int:
        """Clients waiting for pick-up now, queued or with a vehicle en route."""
        return self.queued_clients() + int((self.state.vehicle_state == TO_PICKUP).sum())
