"""Decision steps shorter than an hour, zone matching, one-step patience, fares and empty times.

Expected figures are worked out in the comments from the hand-built cities' numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from savmarl.errors import ConfigError, ScenarioError
from savmarl.scenario import get_builtin
from savmarl.sim import Simulator, check_invariants
from tests.cities import VOT, line_city, requests

STAY = np.array([0, 1])


def start(scenario, **options) -> Simulator:
    sim = Simulator(scenario, **options)
    sim.reset(seed=0)
    return sim


# ------------------------------------------------------------------ steps of any minutes
@pytest.mark.parametrize("minutes", [0, 7, 61, 2.5, True])
def test_a_step_that_does_not_divide_the_hour_is_refused(minutes):
    with pytest.raises(ConfigError, match="step_minutes"):
        Simulator(line_city(), step_minutes=minutes)


def test_short_steps_draw_the_same_clients_and_simulate_the_same_week():
    scenario = get_builtin("atlanta21")
    stay = np.arange(scenario.n_zones)
    runs = {}
    for minutes in (60, 5):
        sim = start(scenario, step_minutes=minutes)
        steps = [sim.step(stay) for _ in range(24 * 60 // minutes)]
        runs[minutes] = (steps, dict(sim.totals), sim.time_min)
    hourly, fine = runs[60][0], runs[5][0]
    assert runs[5][2] == runs[60][2] == 24 * 60.0
    assert runs[5][1] == runs[60][1]  # the same clients, served and abandoned alike
    # each hour is its twelve steps: counts exactly, dollars to float rounding
    for h, hour in enumerate(hourly):
        parts = fine[12 * h : 12 * h + 12]
        assert {p.hour_of_week for p in parts} == {hour.hour_of_week}
        assert [p.hour for p in parts] == list(range(12 * h, 12 * h + 12))
        assert sum(p.requests for p in parts) == hour.requests
        assert sum(p.served for p in parts) == hour.served
        for name in ("wait_cost", "empty_km", "parking_cost", "occupied_km"):
            total = sum(getattr(p, name) for p in parts)
            assert total == pytest.approx(getattr(hour, name), rel=1e-9, abs=1e-9), (h, name)


def test_upcoming_requests_are_cut_at_the_step_boundaries():
    scenario = get_builtin("atlanta21")
    hourly = start(scenario).upcoming_requests(3)
    sim = start(scenario, step_minutes=15)
    steps = sim.upcoming_requests(12)
    for k, part in enumerate(steps):
        assert np.all((part.time >= 15 * k) & (part.time < 15 * k + 15))
    joined = np.concatenate([part.time for part in steps])
    assert np.array_equal(joined, np.concatenate([hour.time for hour in hourly]))


def test_a_step_books_up_to_its_own_end_and_looks_one_step_ahead():
    sim = start(line_city(), step_minutes=10)
    # t=6: a client in zone 1; the pick-up leg runs 6-16, so 4 of its 10 minutes fall in the
    # first step and the client is still waiting at its end.
    first = sim.step(STAY, requests((6.0, 1, 0)))
    assert (first.served, first.waiting) == (0, 1)
    assert first.wait_cost == pytest.approx(VOT * 4 / 60)
    assert sim.time_min == 10.0 and sim.hour_of_week == 0
    second = sim.step(STAY, requests())
    assert second.served == 1 and second.wait_cost == pytest.approx(VOT * 6 / 60)
    # in service from 16: 4 of the step's 10 minutes, the fleet's one vehicle
    assert second.utilisation == pytest.approx(0.4)
    # in service 16-26: due within the coming step (20-30) in zone 0, not within 10-20
    assert sim.movable_vehicles(parked=False).tolist() == [1, 0]
    with pytest.raises(ConfigError, match="requests.time"):
        sim.step(STAY, requests((35.0, 0, 1)))
    check_invariants(sim)


# ------------------------------------------------------------------ zone matching
def test_zone_matching_serves_only_the_zone_own_clients():
    # the only vehicle is parked in zone 0; a client in zone 1 at t=6. Radius matching sends it
    # (10 min); zone matching leaves the client queued until they give up at 6 + 30.
    radius = start(line_city()).step(STAY, requests((6.0, 1, 0)))
    assert radius.served == 1
    sim = start(line_city(), matching="zone")
    zone = sim.step(STAY, requests((6.0, 1, 0)))
    assert (zone.served, zone.abandoned) == (0, 1)
    assert zone.wait_cost == pytest.approx(VOT * 30 / 60)
    # a client in zone 0 is served from zone 0 at the within-zone time, 2 min
    own = start(line_city(), matching="zone").step(STAY, requests((6.0, 0, 1)))
    assert own.served == 1 and own.mean_wait_min == pytest.approx(2.0)
    check_invariants(sim)


def test_under_zone_matching_a_vehicle_relocated_to_the_zone_serves_its_queue():
    sim = start(line_city(), matching="zone")
    moves = np.array([[0, 1], [0, 0]])
    # the vehicle leaves zone 0 at t=0 and reaches zone 1 at 10, where the client of t=3 waits:
    # assigned on the way (eta 10 - 3 + 2 = 9), picked up at 12
    hour = sim.step(STAY, requests((3.0, 1, 0)), rebalance=moves)
    assert hour.served == 1 and hour.mean_wait_min == pytest.approx(9.0)
    assert sim.last_relocations.tolist() == [[0, 1], [0, 0]]


@pytest.mark.parametrize("matching", ["nearest", "", None])
def test_an_unknown_matching_is_refused(matching):
    with pytest.raises(ConfigError, match="matching"):
        Simulator(line_city(), matching=matching)


# ------------------------------------------------------------------ one-step patience
def test_a_client_not_assigned_in_their_step_is_lost_at_its_end():
    # the vehicle in zone 0 serves A (t=0, 2 min away) until 12; B (t=1) queues. With 10-minute
    # steps and one-step patience B is lost at t=10, having waited 9 minutes.
    sim = start(line_city(), step_minutes=10, patience="step")
    step = sim.step(STAY, requests((0.0, 0, 1), (1.0, 0, 1)))
    assert (step.served, step.abandoned, step.waiting) == (1, 1, 0)
    assert step.wait_cost == pytest.approx(VOT * (2 + 9) / 60)
    assert sim.queued_clients() == 0
    # with the scenario's 30 minutes of patience B is still queued after the step
    kept = start(line_city(), step_minutes=10).step(STAY, requests((0.0, 0, 1), (1.0, 0, 1)))
    assert (kept.abandoned, kept.waiting) == (0, 1)
    check_invariants(sim)


def test_an_assigned_client_outlives_the_step():
    # a client in zone 1 at t=6 is assigned the vehicle of zone 0 (10 min away): assigned
    # clients always wait for their vehicle, so the step's end loses nobody
    sim = start(line_city(), step_minutes=10, patience="step")
    first = sim.step(STAY, requests((6.0, 1, 0)))
    assert (first.abandoned, first.waiting) == (0, 1)
    assert sim.step(STAY, requests()).served == 1


# ------------------------------------------------------------------ fares and vehicle time
def with_fares(scenario, fare: float, per_minute: float):
    n = scenario.n_zones
    return scenario.replace(
        fare_per_trip=np.full((24, n, n), fare), vehicle_cost_per_min=per_minute
    )


def test_revenue_is_the_fare_of_each_client_picked_up_and_driving_costs_by_the_minute():
    sim = start(with_fares(line_city(), fare=12.5, per_minute=0.25))
    # as in the single-trip case: 10 min empty to zone 1 (5 km), 10 min in service back
    hour = sim.step(STAY, requests((6.0, 1, 0)))
    assert hour.revenue == pytest.approx(12.5)
    assert hour.vehicle_time_cost == pytest.approx(0.25 * 20)
    assert hour.empty_vehicle_hours == pytest.approx(10 / 60)
    assert hour.profit == pytest.approx(12.5 - 5.0 - hour.empty_cost - hour.parking_cost)
    assert hour.reward("profit") == hour.profit
    # a client who gives up pays nothing
    lost = start(with_fares(line_city(), 12.5, 0.0), matching="zone")
    assert lost.step(STAY, requests((6.0, 1, 0))).revenue == 0.0


def test_fares_are_read_by_the_hour_of_day_of_the_pick_up():
    scenario = line_city()
    fares = np.zeros((24, 2, 2))
    fares[1, 1, 0] = 7.0  # only trips from zone 1 to zone 0 picked up between 01:00 and 02:00
    sim = start(scenario.replace(fare_per_trip=fares), step_minutes=30)
    sim.step(STAY, requests((6.0, 1, 0)))
    assert sim.step(STAY, requests()).revenue == 0.0
    # 01:00: the request of t=66 is picked up at 76
    assert sim.step(STAY, requests((66.0, 1, 0))).revenue == 7.0


def test_empty_legs_take_the_empty_travel_times():
    scenario = line_city()
    empty = np.array(scenario.travel_time_min) * 2  # empty legs twice as slow as trips
    sim = start(scenario.replace(empty_travel_time_min=empty))
    hour = sim.step(STAY, requests((6.0, 1, 0)))
    # 20 min to the pick-up, then the 10-minute trip back: in service 26-36
    assert hour.mean_wait_min == pytest.approx(20.0)
    assert hour.utilisation == pytest.approx(10 / 60)
    check_invariants(sim)


# ------------------------------------------------------------------ the scenario's new fields
def test_a_scenario_without_the_new_fields_keeps_its_digest():
    scenario = get_builtin("atlanta21")
    same = scenario.replace(vehicle_cost_per_min=0.0, start_hour=0, reference_step_minutes=60)
    assert same.content_digest() == scenario.content_digest()
    assert scenario.replace(start_hour=19).content_digest() != scenario.content_digest()
    n = scenario.n_zones
    fares = scenario.replace(fare_per_trip=np.ones((24, n, n)))
    assert fares.content_digest() != scenario.content_digest() and fares != scenario


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("fare_per_trip", np.ones((2, 2))),
        ("fare_per_trip", np.full((24, 2, 2), -1.0)),
        ("fare_per_trip", np.full((24, 2, 2), np.inf)),
        ("empty_travel_time_min", np.zeros((24, 2, 2))),
        ("vehicle_cost_per_min", -0.5),
        ("vehicle_cost_per_min", 1e300),
        ("start_hour", 168),
        ("start_hour", 1.5),
        ("reference_step_minutes", 7),
        ("reference_step_minutes", 0),
    ],
)
def test_bad_new_fields_are_refused_by_name(field, value):
    with pytest.raises(ScenarioError, match=field):
        line_city().replace(**{field: value})
