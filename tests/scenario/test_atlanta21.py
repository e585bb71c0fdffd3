"""The built-in atlanta21 scenario keeps to its documented brief."""

from __future__ import annotations

import numpy as np
import pytest

from savmarl.errors import ScenarioError
from savmarl.scenario import BUILTIN_SCENARIOS, get_builtin, list_scenarios
from savmarl.scenario.builtins.atlanta21 import build_atlanta21
from savmarl.scenario.builtins.build_rl4amod import CITIES as RL4AMOD_CITIES

CORE = 0
INNER = slice(1, 7)
OUTER = slice(7, 21)


@pytest.fixture(scope="module")
def scenario():
    return get_builtin("atlanta21")


def weekday_hours(scenario) -> np.ndarray:
    """Expected trips in each hour of Monday (24,)."""
    return scenario.trips_per_hour_of_week()[:24]


def test_layout_has_21_zones_core_inner_outer(scenario):
    assert scenario.n_zones == 21
    assert scenario.zone_ids == tuple(range(21))
    assert len(set(scenario.zone_names)) == 21
    radius = np.linalg.norm(scenario.centroids_km, axis=1)
    assert radius[CORE] == 0
    assert np.all((radius[INNER] > 3) & (radius[INNER] < 6))
    assert np.all((radius[OUTER] > 9) & (radius[OUTER] < 14))


def test_distances_and_travel_times_are_plausible(scenario):
    d = scenario.distance_km
    assert np.allclose(d, d.T)
    assert np.all(np.diag(d) < d.min(axis=1, initial=np.inf, where=~np.eye(21, dtype=bool)))
    tt = scenario.travel_time_min
    assert tt.shape == (24, 21, 21)
    # Peak legs are slower than night legs everywhere.
    assert np.all(tt[8] > tt[3]) and np.all(tt[17] > tt[3])
    # Implied speeds (less 2 min access) stay within city-street to freeway speeds.
    speed = 60 * d / (tt - 2.0)
    assert speed.min() >= 15 and speed.max() <= 80


def test_weekday_trips_are_30000(scenario):
    per_day = scenario.trips_per_day()
    assert np.allclose(per_day[:5], 30_000, rtol=0.01)
    assert per_day[:5].mean() == pytest.approx(30_000, rel=1e-9)


def test_fleet_is_1000_and_starts_parked(scenario):
    assert scenario.fleet_size == 1000
    assert scenario.initial_vehicles.sum() == 1000
    assert np.all(scenario.initial_vehicles <= scenario.parking_spaces)


def test_core_parking_is_scarcest_and_dearest(scenario):
    fee, spaces = scenario.parking_fee_per_hour, scenario.parking_spaces
    assert fee[CORE] == fee.max() and np.all(fee[CORE] > fee[1:])
    assert spaces[CORE] == spaces.min() and np.all(spaces[CORE] < spaces[1:])
    assert np.all(fee[INNER].min() > fee[OUTER].max())


def test_weekday_has_morning_and_evening_peaks(scenario):
    hourly = weekday_hours(scenario)
    midday, night = hourly[12], hourly[3]
    for peak_hour in (7, 8, 17):
        assert hourly[peak_hour] > 1.2 * midday
        assert hourly[peak_hour] > 10 * night
    assert hourly[12] > hourly[3]


def test_weekend_is_lighter_and_shaped_differently(scenario):
    per_day = scenario.trips_per_day()
    assert np.all(per_day[5:] < per_day[:5].min())
    assert 0.7 <= per_day[5] / per_day[0] <= 0.8
    hours = scenario.trips_per_hour_of_week()
    weekday_shape = hours[:24] / hours[:24].sum()
    saturday_shape = hours[120:144] / hours[120:144].sum()
    assert not np.allclose(weekday_shape, saturday_shape, atol=0.01)
    # Later and midday-centred: the weekend peak falls between 11:00 and 16:00, the
    # weekend's morning-peak hour carries a smaller share than a weekday's, and the night
    # is livelier.
    assert 11 <= int(saturday_shape.argmax()) <= 15
    assert saturday_shape[7] < weekday_shape[7]
    # flatter: a livelier night against its peak than a weekday's
    assert saturday_shape.max() / saturday_shape.min() < weekday_shape.max() / weekday_shape.min()


def test_commute_asymmetry(scenario):
    demand = scenario.demand_per_hour  # Monday is hours 0-23
    into_core = demand[:, 1:, CORE].sum(axis=1)
    out_of_core = demand[:, CORE, 1:].sum(axis=1)
    assert into_core[8] > 1.5 * out_of_core[8]
    assert out_of_core[17] > 1.5 * into_core[17]
    # Suburbs send more to the core in the morning than they get back from it.
    assert demand[8, OUTER, CORE].sum() > demand[8, CORE, OUTER].sum()
    assert demand[17, CORE, OUTER].sum() > demand[17, OUTER, CORE].sum()


def test_jobs_and_residents_follow_the_sources():
    from savmarl.scenario.builtins import atlanta21 as brief

    _, ring, _ = brief._zones()
    residents, jobs = brief.residents_and_jobs(ring)
    assert residents.sum() == pytest.approx(1) and jobs.sum() == pytest.approx(1)
    intown, suburbs = jobs[ring < 2].sum(), jobs[ring == 2].sum()
    assert intown / suburbs == pytest.approx(brief.JOBS_WITHIN_3_MI_PCT / brief.JOBS_3_TO_10_MI_PCT)
    assert jobs[CORE] == pytest.approx(brief.CORE_SHARE_OF_INTOWN_JOBS * intown)


def test_trips_leave_home_in_the_morning_and_return_in_the_evening(scenario):
    demand = scenario.demand_per_hour
    net_out = demand.sum(axis=2) - demand.sum(axis=1)  # (168, n) departures - arrivals
    # the intown districts house more people than jobs: they empty at 8:00 and fill at 18:00
    assert np.all(net_out[8, INNER] > 0) and np.all(net_out[18, INNER] < 0)
    assert net_out[8, CORE] < 0 < net_out[18, CORE]
    # each day balances: every zone receives what it sends
    daily = net_out.reshape(7, 24, -1).sum(axis=1)
    assert np.allclose(daily, 0, atol=1e-6)


def test_the_calibration_has_a_version(scenario):
    from savmarl.scenario.summary import format_summary, scenario_summary

    assert scenario.version == "2"
    assert format_summary(scenario_summary(scenario)).startswith("atlanta21 version 2:")


def test_some_intra_zone_trips(scenario):
    daily = scenario.demand_per_hour[:24].sum(axis=0)
    share = np.trace(daily) / daily.sum()
    assert 0.01 < share < 0.35


def test_building_is_deterministic(scenario):
    assert build_atlanta21() == build_atlanta21()
    assert build_atlanta21() == scenario
    assert get_builtin("atlanta21") is scenario  # cached


def test_registry():
    # the hand-built city, the TLC city and the ten RL4AMOD cities, sorted
    assert list_scenarios() == sorted(["atlanta21", "manhattan61", *RL4AMOD_CITIES])
    assert "atlanta21" in BUILTIN_SCENARIOS
    with pytest.raises(TypeError):
        BUILTIN_SCENARIOS["x"] = build_atlanta21  # type: ignore[index]


@pytest.mark.parametrize("name", ["atlanta-21", "Atlanta21", "", 21])
def test_unknown_name_raises_scenario_error(name):
    with pytest.raises(ScenarioError, match="one of: atlanta21"):
        get_builtin(name)


def test_version_1_can_still_be_built():
    v1, v2 = build_atlanta21(version="1"), build_atlanta21()
    assert v1.version == "1" and v2.version == "2"
    assert np.array_equal(v1.distance_km, v2.distance_km)
    assert not np.array_equal(v1.demand_per_hour, v2.demand_per_hour)
    assert v1.content_digest() != v2.content_digest()
    # version 1's core: a job-heavy weight of 8 drew 5,851 weekday trips, version 2's 3,099
    assert v1.demand_per_hour[:24, 0].sum() == pytest.approx(5851, abs=1)
    with pytest.raises(ScenarioError, match="version"):
        build_atlanta21(version="3")
