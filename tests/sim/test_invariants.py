"""The simulator keeps its invariants every hour, on random cities and on atlanta21 for a week."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from savmarl.scenario import Scenario, ValueOfTime, get_builtin, proportional_placement
from savmarl.scenario.builtins.atlanta21 import build_atlanta21
from savmarl.sim import HourMetrics, InvariantError, Simulator, check_invariants
from savmarl.sim.state import (
    CRUISING,
    HEAP_SIZE,
    IN_SERVICE,
    LEG,
    LIST_POS,
    N_PARKED,
    PARKED,
    RESERVED,
    STATE,
    ZONE,
)

EPS = 1e-9


@st.composite
def scenarios(draw) -> Scenario:
    """Small valid cities, with scarce parking, impatient clients and uneven demand.

    Structure (sizes, parking, patience) is drawn by hypothesis so that it shrinks; the bulk
    arrays come from a generator seeded by hypothesis.
    """
    n = draw(st.integers(1, 5), label="zones")
    fleet = draw(st.integers(1, 4) | st.integers(1, 30), label="fleet")  # small ones queue
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1), label="array seed"))

    if draw(st.booleans(), label="travel times vary by hour"):
        tt = rng.uniform(1.0, 60.0, (24, n, n))
    else:
        tt = np.broadcast_to(rng.uniform(1.0, 60.0, (n, n)), (24, n, n))
    if draw(st.booleans(), label="whole-minute travel times"):  # ties at hour boundaries
        tt = np.round(tt)
    dist = rng.uniform(0.1, 20.0, (n, n))
    peak = draw(st.sampled_from([3.0, 1.0, 0.3, 0.05]), label="max demand rate")
    zero_share = draw(st.sampled_from([0.0, 0.3, 0.9]), label="share of zero rates")
    demand = rng.uniform(0.0, peak, (168, n, n)) * (rng.random((168, n, n)) >= zero_share)

    # Each zone has no, few or plenty of spaces; the total is topped up to the fleet plus a
    # small slack so that vehicles often find their zone full and cruise.
    kinds = draw(st.lists(st.sampled_from(["none", "few", "plenty"]), min_size=n, max_size=n))
    base = {"none": 0, "few": 1, "plenty": fleet}
    spaces = np.array([base[kind] + (kind == "few") * (z % 2) for z, kind in enumerate(kinds)])
    slack = draw(st.integers(0, 3), label="spare spaces")
    topped = draw(st.integers(0, n - 1), label="zone topped up")
    spaces[topped] += max(0, fleet + slack - int(spaces.sum()))
    initial = proportional_placement(fleet, rng.random(n), spaces)

    if draw(st.booleans(), label="fixed value of time"):
        vot = ValueOfTime("fixed", draw(st.floats(1.0, 60.0)), 0.0)
    else:
        vot = ValueOfTime("lognormal", draw(st.floats(1.0, 60.0)), draw(st.floats(0.0, 1.5)))
    return Scenario(
        name="random",
        zone_ids=tuple(range(n)),
        zone_names=tuple(f"z{z}" for z in range(n)),
        centroids_km=rng.uniform(-10, 10, (n, 2)),
        travel_time_min=tt,
        distance_km=dist,
        demand_per_hour=demand,
        parking_spaces=spaces,
        parking_fee_per_hour=rng.uniform(0.0, 5.0, n),
        fleet_size=fleet,
        initial_vehicles=initial,
        value_of_time=vot,
        energy_cost_per_km=draw(st.floats(0.0, 1.0), label="energy cost"),
        max_wait_min=draw(st.floats(1.0, 120.0), label="patience"),
    )


def random_decisions(rng: np.random.Generator, n: int, stay_share: float) -> np.ndarray:
    """Per zone: stay with probability ``stay_share``, else send vehicles to a random zone."""
    stay = rng.random(n) < stay_share
    return np.where(stay, np.arange(n), rng.integers(0, n, n))


def assert_hour_is_sane(hour: HourMetrics, scenario: Scenario, waiting_at_start: int) -> None:
    """Checks on one hour's metrics that hold whatever the city and the decisions."""
    fleet = scenario.fleet_size
    values = hour.as_dict()
    for name, value in values.items():
        assert math.isfinite(value), name
        if name not in ("paper_reward", "profit"):  # rewards: the others are amounts
            assert value >= 0, name
    assert hour.paper_reward <= 0
    assert hour.profit == pytest.approx(
        hour.revenue - hour.vehicle_time_cost - hour.empty_cost - hour.parking_cost
    )
    # Clients are conserved over the hour.
    assert waiting_at_start + hour.requests == hour.served + hour.abandoned + hour.waiting
    assert hour.served <= hour.requests + waiting_at_start
    assert hour.queued <= hour.waiting
    assert hour.waiting <= hour.n_waiting_clients <= waiting_at_start + hour.requests
    if hour.served == 0:
        assert hour.mean_wait_min == hour.p95_wait_min == 0
    else:
        assert hour.mean_wait_min > 0 and hour.p95_wait_min > 0  # every leg takes >= 1 min
    # A vehicle-hour is spent at most once: parked, with a client, or driving empty.
    assert 0 <= hour.utilisation <= 1
    assert hour.parked_vehicle_hours + hour.utilisation * fleet <= fleet * (1 + EPS)
    fee = scenario.parking_fee_per_hour
    pvh = hour.parked_vehicle_hours
    assert fee.min() * pvh * (1 - EPS) <= hour.parking_cost <= fee.max() * pvh * (1 + EPS)
    assert hour.empty_cost == pytest.approx(hour.empty_km * scenario.energy_cost_per_km)
    assert hour.n_parked_vehicles <= fleet
    assert hour.n_empty_vehicles <= fleet
    if hour.empty_km > 0:
        assert hour.n_empty_vehicles > 0
    if hour.wait_cost > 0:
        assert hour.n_waiting_clients > 0


def run_checked(sim: Simulator, hours: int, decision_seed: int, stay_share: float) -> None:
    """Step ``hours`` hours under random decisions, checking everything after every hour."""
    rng = np.random.default_rng(decision_seed)
    waiting = 0
    for _ in range(hours):
        hour = sim.step(random_decisions(rng, sim.n_zones, stay_share))
        check_invariants(sim)
        assert_hour_is_sane(hour, sim.scenario, waiting)
        assert hour.waiting == sim.waiting_clients()
        assert hour.queued == sim.queued_clients()
        assert sum(sim.vehicles_by_state().values()) == sim.scenario.fleet_size
        assert np.all(sim.free_parking() >= 0)
        waiting = hour.waiting


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scenario=scenarios(),
    hours=st.integers(6, 30),
    start_hour=st.integers(0, 167),
    seed=st.integers(0, 2**32 - 1),
    stay_share=st.sampled_from([0.0, 0.5, 0.9]),
)
def test_invariants_hold_every_hour_on_random_cities(scenario, hours, start_hour, seed, stay_share):
    sim = Simulator(scenario, start_hour=start_hour)
    sim.reset(seed)
    check_invariants(sim)
    run_checked(sim, hours, seed + 1, stay_share)


def test_atlanta21_keeps_invariants_for_a_week_of_random_decisions():
    scenario = get_builtin("atlanta21")
    sim = Simulator(scenario)
    sim.reset(seed=2024)
    run_checked(sim, 168, decision_seed=7, stay_share=0.5)
    assert sim.totals["served"] > 0.9 * sim.totals["requests"] > 0


# ---------------------------------------------------------------- the checker can fail
@pytest.fixture(scope="module")
def running_sim() -> Simulator:
    """atlanta21 early on Monday under random decisions, once every vehicle state is present."""
    sim = Simulator(build_atlanta21(version="1"))  # its peaks bring every state in a day
    sim.reset(seed=5)
    rng = np.random.default_rng(6)
    while not all(count > 0 for count in sim.vehicles_by_state().values()):
        assert sim.hour < 24
        sim.step(random_decisions(rng, sim.n_zones, 0.5))
    return sim


def first(sim: Simulator, state: int) -> int:
    return int(np.flatnonzero(sim.state.vehicle_int[:, STATE] == state)[0])


def add_parked(sim: Simulator) -> None:
    z = int(np.argmax(sim.state.zone_int[:, N_PARKED]))
    sim.state.zone_int[z, N_PARKED] += 1


def park_in_service_vehicle(sim: Simulator) -> None:
    sim.state.vehicle_int[first(sim, IN_SERVICE), STATE] = PARKED


def park_cruiser_without_leg(sim: Simulator) -> None:
    sim.state.vehicle_int[first(sim, CRUISING), LEG] = 0


def serve_a_phantom(sim: Simulator) -> None:
    sim.totals["served"] += 1


def lose_a_request(sim: Simulator) -> None:
    sim.totals["requests"] -= 1


def drop_reservation(sim: Simulator) -> None:
    z = sim.state.vehicle_int[first(sim, CRUISING), ZONE]
    sim.state.zone_int[z, RESERVED] -= 1


def leg_end_in_the_past(sim: Simulator) -> None:
    size = int(sim.state.counters[HEAP_SIZE])
    sim.state.heap_time[size - 1] = sim.time_min - 1.0


def vehicle_outside_the_city(sim: Simulator) -> None:
    sim.state.vehicle_int[first(sim, IN_SERVICE), ZONE] = sim.n_zones


def swap_stack_positions(sim: Simulator) -> None:
    vi = sim.state.vehicle_int
    z = int(np.argmax(sim.state.zone_int[:, N_PARKED]))
    a, b = sim.state.parked[z, :2]
    vi[a, LIST_POS], vi[b, LIST_POS] = vi[b, LIST_POS], vi[a, LIST_POS]


CORRUPTIONS = {
    add_parked: "parked stacks disagree",
    park_in_service_vehicle: "a parked vehicle is on a leg",
    park_cruiser_without_leg: "a moving vehicle has no leg",
    serve_a_phantom: "requests",
    lose_a_request: "requests",
    drop_reservation: "reservations disagree",
    leg_end_in_the_past: "a leg end lies in the past",
    vehicle_outside_the_city: "a vehicle is in no zone",
    swap_stack_positions: "stack pos",
}


@pytest.mark.parametrize(
    ("corrupt", "message"), CORRUPTIONS.items(), ids=[f.__name__ for f in CORRUPTIONS]
)
def test_checker_catches_a_corrupted_state(running_sim, corrupt, message):
    broken = copy.deepcopy(running_sim)
    check_invariants(broken)  # the copy itself is sound
    corrupt(broken)
    with pytest.raises(InvariantError, match=message):
        check_invariants(broken)
    check_invariants(running_sim)  # and the original untouched


def test_checker_catches_parking_over_capacity():
    """A vehicle moved, consistently in every list, into a full zone breaks only capacity."""
    scenario = Scenario(
        name="full",
        zone_ids=(0, 1),
        zone_names=("a", "b"),
        centroids_km=np.zeros((2, 2)),
        travel_time_min=np.full((24, 2, 2), 5.0),
        distance_km=np.ones((2, 2)),
        demand_per_hour=np.zeros((168, 2, 2)),
        parking_spaces=[2, 3],
        parking_fee_per_hour=[1.0, 1.0],
        fleet_size=3,
        initial_vehicles=[2, 1],
    )
    sim = Simulator(scenario)
    sim.reset(seed=0)
    check_invariants(sim)
    s = sim.state
    v = s.parked[1, 0]
    s.zone_int[1, N_PARKED] = 0
    s.parked[0, 2] = v
    s.zone_int[0, N_PARKED] = 3
    s.vehicle_int[v, ZONE] = 0
    s.vehicle_int[v, LIST_POS] = 2
    with pytest.raises(InvariantError, match=r"over capacity in zones \[0\]"):
        check_invariants(sim)
