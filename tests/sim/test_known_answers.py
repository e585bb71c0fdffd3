"""Hand-built 2- and 3-zone cities whose waits, distances, fees and rewards are worked out on paper.

Every expected figure below is derived in the comment beside it from the scenario's numbers;
none was read off a simulation run.
"""

from __future__ import annotations

import numpy as np
import pytest

from savmarl import Scenario, ValueOfTime
from savmarl.sim import Simulator, check_invariants, sample_hours
from tests.cities import GAS, VOT, line_city, requests


def start(scenario: Scenario) -> Simulator:
    sim = Simulator(scenario)
    sim.reset(seed=0)
    return sim


def test_single_trip_from_a_parked_vehicle():
    sim = start(line_city())
    # t=6: a client in zone 1 wants zone 0. The vehicle parked in zone 0 drives 10 min / 5 km
    # empty, picks up at 16 (wait 10 min), drops off in zone 0 at 26 and parks there again.
    hour = sim.step(np.array([0, 1]), requests((6.0, 1, 0)))
    check_invariants(sim)
    assert (hour.requests, hour.served, hour.abandoned, hour.waiting) == (1, 1, 0, 0)
    assert hour.mean_wait_min == pytest.approx(10.0)
    assert hour.p95_wait_min == pytest.approx(10.0)
    assert hour.empty_km == pytest.approx(5.0)
    assert hour.occupied_km == pytest.approx(5.0)
    assert hour.utilisation == pytest.approx(10 / 60)  # 10 min in service out of 60
    # parked in zone 0 ($2/h) for 0-6 and 26-60: 40 min
    assert hour.parked_vehicle_hours == pytest.approx(40 / 60)
    assert hour.parking_cost == pytest.approx(2.0 * 40 / 60)
    assert hour.wait_cost == pytest.approx(VOT * 10 / 60)  # $5
    assert hour.empty_cost == pytest.approx(GAS * 5.0)
    assert (hour.n_waiting_clients, hour.n_empty_vehicles, hour.n_parked_vehicles) == (1, 1, 1)
    # one member in each set, so each mean is the sum
    assert hour.paper_reward == pytest.approx(-(5.0 + 0.5 + 4 / 3))
    assert hour.total_cost == pytest.approx(5.0 + 0.5 + 4 / 3)
    assert hour.reward("total_cost") == pytest.approx(-hour.total_cost)


def study_step(sim: Simulator, destinations, trips):
    """One hour in the study's reading: parked vehicles follow their zone's decision too."""
    return sim.step(destinations, trips, rebalance=sim.parked_moves(destinations))


def test_relocation_moves_parked_vehicles_at_the_hour_start():
    sim = start(line_city())
    # zone 0's decision is zone 1: its parked vehicle leaves at t=0 (10 min, 5 km empty) and
    # parks in zone 1 ($1/h) from t=10 to 60.
    hour = study_step(sim, np.array([1, 1]), requests())
    check_invariants(sim)
    assert hour.relocations == 1 and hour.cruises == 0
    assert hour.empty_km == pytest.approx(5.0)
    assert hour.parking_cost == pytest.approx(1.0 * 50 / 60)
    assert hour.paper_reward == pytest.approx(-(0.5 + 50 / 60))
    assert sim.parked_per_zone().tolist() == [0, 1]


def test_a_full_destination_sends_the_vehicle_cruising_to_the_nearest_free_zone():
    # zone 1 has no spaces: the relocated vehicle arrives at t=10, reserves zone 0's space,
    # cruises back (10 min, 5 km) and parks there at t=20 for the remaining 40 min at $2/h.
    sim = start(line_city(spaces=(1, 0)))
    hour = study_step(sim, np.array([1, 1]), requests())
    check_invariants(sim)
    assert (hour.relocations, hour.cruises) == (1, 1)
    assert hour.empty_km == pytest.approx(10.0)
    assert hour.n_empty_vehicles == 1  # one vehicle, counted once
    assert hour.parking_cost == pytest.approx(2.0 * 40 / 60)
    assert hour.paper_reward == pytest.approx(-(GAS * 10.0 + 4 / 3))
    assert sim.parked_per_zone().tolist() == [1, 0]


def test_queue_is_served_first_come_first_served_when_the_vehicle_frees_up():
    sim = start(line_city())
    # t=0: A (0 -> 1) takes the vehicle parked in zone 0: 2 min / 1 km pick-up, wait 2,
    #      in service 2-12. t=1: B (0 -> 1) finds no vehicle and queues.
    # t=12: drop-off in zone 1; B is served: 10 min / 5 km pick-up, picked up at 22 (wait 21),
    #      in service 22-32, then parks in zone 1 ($1/h) for 28 min.
    hour = sim.step(np.array([0, 1]), requests((0.0, 0, 1), (1.0, 0, 1)))
    check_invariants(sim)
    assert (hour.served, hour.abandoned, hour.waiting) == (2, 0, 0)
    assert hour.mean_wait_min == pytest.approx(11.5)
    assert hour.p95_wait_min == pytest.approx(2 + 0.95 * (21 - 2))  # linear interpolation
    assert hour.empty_km == pytest.approx(1.0 + 5.0)
    assert hour.occupied_km == pytest.approx(10.0)
    assert hour.wait_cost == pytest.approx(VOT * (2 + 21) / 60)
    assert hour.parking_cost == pytest.approx(1.0 * 28 / 60)
    assert hour.paper_reward == pytest.approx(-(VOT * 23 / 60 / 2 + GAS * 6 + 28 / 60))


def test_a_queued_client_gives_up_after_the_maximum_wait():
    sim = start(line_city(max_wait=10.0))
    # as above, but B gives up at t=11, before the vehicle frees up at 12; the vehicle then
    # parks in zone 1 for 48 min. B's 10 minutes of waiting still cost.
    hour = sim.step(np.array([0, 1]), requests((0.0, 0, 1), (1.0, 0, 1)))
    check_invariants(sim)
    assert (hour.served, hour.abandoned, hour.waiting) == (1, 1, 0)
    assert hour.wait_cost == pytest.approx(VOT * (2 + 10) / 60)
    assert hour.n_waiting_clients == 2
    assert hour.mean_wait_min == pytest.approx(2.0)  # only picked-up clients
    assert hour.paper_reward == pytest.approx(-(VOT * 12 / 60 / 2 + GAS * 1 + 48 / 60))
    assert sim.totals == {"requests": 2, "served": 1, "abandoned": 1}


def test_costs_are_split_between_the_hours_an_interval_spans():
    sim = start(line_city())
    # t=55: a client in zone 1; pick-up leg 55-65 (5 km) so 5 min of wait and 2.5 km fall in
    # each hour. Service 65-75, then the vehicle parks in zone 0 for 45 min of hour 1.
    first = sim.step(np.array([0, 1]), requests((55.0, 1, 0)))
    second = sim.step(np.array([0, 1]), requests())
    check_invariants(sim)
    assert (first.served, first.waiting, second.served, second.waiting) == (0, 1, 1, 0)
    assert first.wait_cost == pytest.approx(VOT * 5 / 60)
    assert second.wait_cost == pytest.approx(VOT * 5 / 60)
    assert first.empty_km == pytest.approx(2.5) and second.empty_km == pytest.approx(2.5)
    assert second.mean_wait_min == pytest.approx(10.0)
    assert first.parking_cost == pytest.approx(2.0 * 55 / 60)
    assert second.parking_cost == pytest.approx(2.0 * 45 / 60)
    assert first.paper_reward == pytest.approx(-(2.5 + 0.25 + 2.0 * 55 / 60))
    assert second.paper_reward == pytest.approx(-(2.5 + 0.25 + 1.5))


def test_a_relocating_vehicle_is_matched_when_it_is_nearest():
    # zones 0-1-2 on a line; one vehicle parked in zone 0 (relocating to 1 this hour), one
    # parked in zone 2. At t=5 a client in zone 1 wants zone 0. The relocating vehicle arrives
    # in zone 1 at t=10 and needs 2 min more: eta 7 < 10 for the parked one in zone 2.
    sim = start(line_city(spaces=(1, 1, 1), initial=(1, 0, 1), fees=(2.0, 1.0, 0.5)))
    hour = study_step(sim, np.array([1, 1, 2]), requests((5.0, 1, 0)))
    check_invariants(sim)
    assert hour.served == 1
    assert hour.mean_wait_min == pytest.approx(7.0)
    # relocation 0->1 (5 km), pick-up inside zone 1 (1 km) 10-12, service 1->0 12-22 (5 km),
    # then zone 0's decision sends it to zone 1 again (5 km, 22-32), where it parks.
    assert hour.empty_km == pytest.approx(5.0 + 1.0 + 5.0)
    assert hour.occupied_km == pytest.approx(5.0)
    assert hour.relocations == 2
    assert sim.parked_per_zone().tolist() == [0, 1, 1]
    # zone 2's vehicle never moved: a full hour at $0.5; the other parks in zone 1 for 28 min
    assert hour.parking_cost == pytest.approx(0.5 + 1.0 * 28 / 60)
    assert hour.n_parked_vehicles == 2


def test_a_parked_vehicle_wins_a_tie_with_a_moving_one():
    # the client at t=8 in zone 1: the vehicle relocating 0 -> 1 arrives at 10 and needs 2
    # more (eta 4); a vehicle parked in zone 1 needs 2 and must win.
    sim = start(line_city(spaces=(1, 2), initial=(1, 1)))
    hour = sim.step(np.array([1, 1]), requests((8.0, 1, 1)))
    check_invariants(sim)
    assert hour.mean_wait_min == pytest.approx(2.0)


def test_demand_counts_match_the_poisson_rates():
    rates = np.array([[0.5, 3.0], [1.5, 0.0]])
    hours = 2000
    drawn = sample_hours(
        np.random.default_rng(0), np.broadcast_to(rates, (hours, 2, 2)), 0.0, ValueOfTime()
    )
    counts = np.zeros((2, 2))
    for h, block in enumerate(drawn):
        assert np.all(np.diff(block.time) >= 0)
        assert np.all((block.time >= 60 * h) & (block.time < 60 * h + 60))
        np.add.at(counts, (block.origin, block.destination), 1)
    assert counts[1, 1] == 0
    # within 5 standard errors of the Poisson means: fails only if the rates are wrong
    error = np.abs(counts / hours - rates)
    assert np.all(error <= 5 * np.sqrt(rates / hours))
