"""The pick-up radius, per-zone queues, routing and rebalancing, on cities worked out on paper.

Every expected figure is derived in the comment beside it from the city's numbers (zones on a
line 10 min and 5 km apart, 2 min and 1 km inside a zone; see tests/cities.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from savmarl import ConfigError, ScenarioError
from savmarl.sim import Simulator, check_invariants
from tests.cities import VOT, line_city, requests

THREE = {"spaces": (1, 1, 1), "fees": (2.0, 1.0, 0.5)}
STAY3 = np.array([0, 1, 2])


def start(**city) -> Simulator:
    sim = Simulator(line_city(**city))
    sim.reset(seed=0)
    return sim


def radius(minutes: float, **city) -> Simulator:
    sim = Simulator(line_city(**city).replace(max_pickup_min=minutes))
    sim.reset(seed=0)
    return sim


def test_a_client_out_of_reach_queues_while_a_vehicle_stays_parked():
    sim = radius(15.0, initial=(1, 0, 0), **THREE)
    # t=5: a client in zone 2 (20 min from the vehicle parked in zone 0, over the 15-minute
    # radius) queues; the vehicle stays parked. Patience 30: the client gives up at t=35.
    hour = sim.step(STAY3, requests((5.0, 2, 1)))
    check_invariants(sim)
    assert (hour.requests, hour.served, hour.abandoned, hour.waiting) == (1, 0, 1, 0)
    assert hour.wait_cost == pytest.approx(VOT * 30 / 60)  # 30 min at $30/h: $15
    assert hour.parking_cost == pytest.approx(2.0)  # parked in zone 0 all hour at $2/h
    assert hour.empty_km == 0.0
    assert hour.paper_reward == pytest.approx(-(15.0 + 2.0))
    assert sim.parked_per_zone().tolist() == [1, 0, 0]


def test_without_a_radius_the_same_client_is_fetched():
    sim = radius(math.inf, initial=(1, 0, 0), **THREE)
    # the vehicle drives 20 min / 10 km to zone 2: the client is picked up at 25 (wait 20)
    hour = sim.step(STAY3, requests((5.0, 2, 1)))
    check_invariants(sim)
    assert (hour.served, hour.abandoned) == (1, 0)
    assert hour.mean_wait_min == pytest.approx(20.0)


def test_a_vehicle_freed_in_reach_serves_the_queued_client():
    sim = radius(15.0, initial=(1, 0, 0), **THREE)
    # t=0: X (0 -> 1) takes the vehicle: pick-up at 2 (wait 2), drop-off in zone 1 at 12.
    # t=1: Y in zone 2 finds no free vehicle and queues in zone 2's queue.
    # t=12: freed in zone 1, 10 min from zone 2 (within 15): picks Y up at 22 (wait 21);
    #       Y rides 2 -> 0 (20 min) to 42 and the vehicle parks in zone 0.
    hour = sim.step(STAY3, requests((0.0, 0, 1), (1.0, 2, 0)))
    check_invariants(sim)
    assert (hour.served, hour.abandoned, hour.waiting) == (2, 0, 0)
    assert hour.mean_wait_min == pytest.approx((2 + 21) / 2)
    # empty: 1 km to X, 5 km from zone 1 to zone 2 for Y
    assert hour.empty_km == pytest.approx(6.0)
    assert sim.parked_per_zone().tolist() == [1, 0, 0]


def test_a_freed_vehicle_serves_the_oldest_client_in_reach_not_the_oldest_of_all():
    sim = radius(15.0, initial=(0, 0, 1), **THREE)
    # t=0: R (2 -> 2) takes the vehicle parked in zone 2: pick-up at 2, drop-off at 4.
    # t=1: P queues in zone 0 (20 min from zone 2: out of reach even when the vehicle frees).
    # t=2: Q queues in zone 1 (10 min from zone 2).
    # t=4: freed in zone 2, the vehicle takes Q, the oldest client in reach: pick-up at 14
    #      (wait 12); Q rides 1 -> 2 to 24, and the vehicle parks in zone 2 again.
    # P is never in reach and gives up at t=31.
    hour = sim.step(STAY3, requests((0.0, 2, 2), (1.0, 0, 1), (2.0, 1, 2)))
    check_invariants(sim)
    assert (hour.served, hour.abandoned, hour.waiting) == (2, 1, 0)
    assert hour.mean_wait_min == pytest.approx((2 + 12) / 2)
    assert sim.parked_per_zone().tolist() == [0, 0, 1]


def test_an_idle_vehicle_arriving_in_reach_serves_the_queue():
    sim = radius(15.0, initial=(1, 0, 0), max_wait=120.0, **THREE)
    # hour 0: a client in zone 2 at t=5 is out of reach (20 min) and queues.
    sim.step(STAY3, requests((5.0, 2, 0)))
    assert sim.queued_clients() == 1
    # hour 1: the vehicle is moved to zone 1 at t=60 and arrives at 70, 10 min from zone 2:
    # it serves the client at once, picking them up at 80 (wait 75 min from t=5).
    moves = np.zeros((3, 3), np.int64)
    moves[0, 1] = 1
    hour = sim.step(STAY3, requests(), rebalance=moves)
    check_invariants(sim)
    assert (hour.served, hour.relocations) == (1, 1)
    assert hour.mean_wait_min == pytest.approx(75.0)


def test_parked_vehicles_stay_unless_the_rebalancing_moves_them():
    sim = start()
    # zone 0's routing names zone 1, but no vehicle is freed: the parked vehicle stays.
    hour = sim.step(np.array([1, 1]), requests())
    assert (hour.relocations, hour.empty_km) == (0, 0.0)
    assert sim.parked_per_zone().tolist() == [1, 0]
    # the study's reading: every parked vehicle follows its zone's decision
    hour = sim.step(np.array([1, 1]), requests(), rebalance=sim.parked_moves(np.array([1, 1])))
    assert hour.relocations == 1 and hour.empty_km == pytest.approx(5.0)
    assert sim.parked_per_zone().tolist() == [0, 1]


def test_a_routing_matrix_sends_freed_vehicles_by_its_probabilities():
    scenario = line_city(spaces=(400, 400), initial=(400, 0))
    sim = Simulator(scenario)
    sim.reset(seed=3)
    # 400 intra-zone trips in zone 0 free 400 vehicles there; each goes to zone 1 with p=0.25
    trips = requests(*[(0.1 * i, 0, 0) for i in range(400)])
    route = np.array([[0.75, 0.25], [0.0, 1.0]])
    hour = sim.step(route, trips)
    check_invariants(sim)
    share = hour.relocations / 400
    assert abs(share - 0.25) < 4 * math.sqrt(0.25 * 0.75 / 400)  # within 4 standard errors


def test_routing_draws_come_from_the_decision_stream_never_the_demand_stream():
    scenario = line_city(spaces=(50, 50), initial=(50, 0))
    draws = []
    for route in (np.array([0, 1]), np.array([[0.5, 0.5], [0.0, 1.0]])):
        sim = Simulator(scenario.replace(demand_per_hour=np.full((168, 2, 2), 10.0)))
        sim.reset(seed=11)
        for _ in range(3):
            sim.step(route)
        draws.append(sim.last_requests.time.copy())
    # the clients of hour 3 are the same whether or not the routing drew destinations
    assert np.array_equal(draws[0], draws[1])


@pytest.mark.parametrize(
    ("route", "field"),
    [
        (np.array([[0.5, 0.6], [0.0, 1.0]]), "route[0]"),  # sums to 1.1
        (np.array([[1.0, 0.0], [-0.5, 1.5]]), "route[1]"),  # a negative entry
        (np.array([[np.nan, 1.0], [0.0, 1.0]]), "route[0]"),
        (np.array([0, 2]), "route[1]"),  # a zone outside 0..1
        (np.array([0.0, 1.0]), "route"),  # destinations must be integers
    ],
)
def test_a_bad_routing_names_its_row(route, field):
    sim = start()
    with pytest.raises(ConfigError) as error:
        sim.step(route, requests())
    assert error.value.field == field


def test_a_rebalancing_larger_than_the_parked_fleet_names_its_row():
    sim = start()
    with pytest.raises(ConfigError) as error:
        sim.step(np.array([0, 1]), requests(), rebalance=np.array([[0, 2], [0, 0]]))
    assert error.value.field == "rebalance[0]" and "1 vehicles parked" in str(error.value)
    with pytest.raises(ConfigError, match="counts >= 0"):
        sim.step(np.array([0, 1]), requests(), rebalance=np.array([[0, 0], [-1, 0]]))


@pytest.mark.parametrize("bad", [-1.0, 0.0, math.nan, "15"])
def test_a_bad_pickup_radius_is_a_scenario_error(bad):
    with pytest.raises(ScenarioError) as error:
        line_city().replace(max_pickup_min=bad)
    assert error.value.field == "max_pickup_min"
