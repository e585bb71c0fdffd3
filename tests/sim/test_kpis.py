"""The KPI declarations: what they build is what the explicit formulas gave, bit for bit, and a
declaration is checked when it is made."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

from savmarl.scenario import get_builtin
from savmarl.sim import EpisodeSummary, HourMetrics, Simulator, summarize
from savmarl.sim import metrics as m
from savmarl.sim.metrics import KPIS, SUM, Kpi, hour_metrics, hour_reward, kpi_names


def _explicit_hour(out, hour, hour_of_week, fleet_size, energy_cost_per_km) -> dict:
    """`hour_metrics` as it was written out field by field before the declarations."""
    served = int(out[m.SERVED])
    return dict(
        hour=hour, hour_of_week=hour_of_week, requests=int(out[m.REQUESTS]), served=served,
        abandoned=int(out[m.ABANDONED]), waiting=int(out[m.WAITING_AT_END]),
        queued=int(out[m.QUEUED_AT_END]),
        mean_wait_min=float(out[m.WAIT_SUM_MIN] / served) if served else 0.0,
        p95_wait_min=float(out[m.WAIT_P95_MIN]), empty_km=float(out[m.EMPTY_KM]),
        occupied_km=float(out[m.OCCUPIED_KM]),
        parked_vehicle_hours=float(out[m.PARKED_VEHICLE_HOURS]),
        parking_cost=float(out[m.PARKING_COST]),
        empty_cost=float(out[m.EMPTY_KM] * energy_cost_per_km),
        wait_cost=float(out[m.WAIT_COST]),
        utilisation=float(out[m.IN_SERVICE_VEHICLE_HOURS] / (fleet_size * out[m.STEP_HOURS])),
        n_waiting_clients=int(out[m.N_WAITING_CLIENTS]),
        n_empty_vehicles=int(out[m.N_EMPTY_VEHICLES]),
        n_parked_vehicles=int(out[m.N_PARKED_VEHICLES]), relocations=int(out[m.RELOCATIONS]),
        cruises=int(out[m.CRUISES]),
        empty_vehicle_hours=float(out[m.EMPTY_VEHICLE_HOURS]), revenue=float(out[m.REVENUE]),
        vehicle_time_cost=float(out[m.VEHICLE_TIME_COST]),
    )  # fmt: skip


def _explicit_summary(hours, fleet_size: int) -> dict:
    """`summarize` as it was written out field by field before the declarations."""
    total = lambda name: sum(getattr(h, name) for h in hours)  # noqa: E731
    served, requests = total("served"), total("requests")
    empty_km, occupied_km = total("empty_km"), total("occupied_km")
    wait_sum = sum(h.mean_wait_min * h.served for h in hours)
    p95 = sum(h.p95_wait_min * h.served for h in hours)
    total_cost = total("total_cost")
    return dict(
        hours=len(hours), requests=requests, served=served, abandoned=total("abandoned"),
        waiting_at_end=hours[-1].waiting,
        served_share=served / requests if requests else 0.0,
        mean_wait_min=wait_sum / served if served else 0.0,
        p95_wait_min=p95 / served if served else 0.0,
        empty_km=empty_km, occupied_km=occupied_km,
        empty_km_share=empty_km / (empty_km + occupied_km) if empty_km + occupied_km else 0.0,
        parked_vehicle_hours=total("parked_vehicle_hours"), parking_cost=total("parking_cost"),
        empty_cost=total("empty_cost"), wait_cost=total("wait_cost"), total_cost=total_cost,
        paper_reward=total("paper_reward"), total_cost_reward=-total_cost,
        utilisation=total("utilisation") / len(hours),
        trips_per_vehicle_per_day=served / fleet_size / (len(hours) / 24),
        relocations=total("relocations"),
        empty_vehicle_hours=total("empty_vehicle_hours"), revenue=total("revenue"),
        vehicle_time_cost=total("vehicle_time_cost"), profit=total("profit"),
    )  # fmt: skip


def _same(got: dict, want: dict) -> None:
    assert list(got) == list(want)  # the same fields in the same order
    for name, value in want.items():
        assert type(got[name]) is type(value), name
        assert got[name] == value or (math.isnan(got[name]) and math.isnan(value)), name


@pytest.fixture(scope="module")
def hours() -> list:
    """30 hours of atlanta21 under uniformly random destinations."""
    scenario = get_builtin("atlanta21")
    sim = Simulator(scenario)
    sim.reset(seed=11)
    rng = np.random.default_rng(11)
    return [sim.step(rng.integers(0, scenario.n_zones, scenario.n_zones)) for _ in range(30)]


def test_hour_metrics_is_the_explicit_formulas_bit_for_bit():
    rng = np.random.default_rng(0)
    for case in range(200):
        out = rng.random(m.N_SLOTS) * rng.choice([1.0, 1e3, 1e6])
        out[[m.REQUESTS, m.SERVED, m.N_WAITING_CLIENTS, m.RELOCATIONS]] = rng.integers(0, 9, 4)
        if case % 4 == 0:
            out[m.SERVED] = 0.0  # no one served: the mean wait is 0
        got = dataclasses.asdict(hour_metrics(out, case, case % 168, 1000, 0.09))
        _same(got, _explicit_hour(out, case, case % 168, 1000, 0.09))


def test_summarize_is_the_explicit_formulas_bit_for_bit(hours):
    for part in (hours, hours[:1], hours[5:17]):
        _same(dataclasses.asdict(summarize(part, 1000)), _explicit_summary(part, 1000))


def test_the_hour_and_its_derived_entries(hours):
    hour = hours[3]
    values = hour.as_dict()
    assert list(values) == [*(f.name for f in dataclasses.fields(HourMetrics)), "paper_reward",
                            "total_cost", "profit"]  # fmt: skip
    assert tuple(values) == m.HOUR_ENTRIES
    assert values["total_cost"] == hour.wait_cost + hour.empty_cost + hour.parking_cost
    assert values["profit"] == (
        hour.revenue - hour.vehicle_time_cost - hour.empty_cost - hour.parking_cost
    )
    assert HourMetrics.from_dict(values) == hour
    with pytest.raises(dataclasses.FrozenInstanceError):
        hour.served = 0


def test_the_four_rewards_are_defined_once(hours):
    hour = hours[4]
    assert hour.reward("paper") == hour_reward(hour, "paper") == hour.paper_reward
    assert hour.reward("total_cost") == -hour.total_cost
    assert hour.reward("cost_per_vehicle", 1000) == -hour.total_cost / 1000
    assert hour_reward(hour, "cost_per_vehicle", 7) == -hour.total_cost / 7
    with pytest.raises(ValueError, match="needs the fleet size"):
        hour.reward("cost_per_vehicle")
    assert hour.reward("profit") == hour_reward(hour, "profit") == hour.profit
    with pytest.raises(ValueError, match="expected one of"):
        hour.reward("revenue")


def test_every_declaration_builds_its_fields():
    hourly = [k.name for k in KPIS if k.hourly == "field"]
    assert [f.name for f in dataclasses.fields(HourMetrics)] == ["hour", "hour_of_week", *hourly]
    run = [k.summary_name for k in KPIS if k.run is not None]
    assert [f.name for f in dataclasses.fields(EpisodeSummary)] == ["hours", *run]
    for f in dataclasses.fields(HourMetrics)[2:]:
        assert f.metadata["doc"] and f.metadata["unit"], f.name
        assert f.name in HourMetrics.__doc__
    assert len({k.name for k in KPIS}) == len({k.summary_name for k in KPIS}) == len(KPIS)
    assert m.kpi("waiting_at_end") is m.kpi("waiting")


def test_the_records_each_kpi_declares():
    assert kpi_names("week") == (
        "requests", "served", "abandoned", "mean_wait_min", "empty_km_share", "parking_cost",
        "empty_cost", "wait_cost", "total_cost", "paper_reward", "utilisation",
    )  # fmt: skip
    assert set(kpi_names("eval")) == {*kpi_names("week"), "empty_km", "relocations"}
    assert kpi_names("report") == (
        "served_share", "mean_wait_min", "empty_km_share", "parking_cost", "empty_cost",
        "wait_cost", "total_cost", "utilisation", "trips_per_vehicle_per_day",
    )  # fmt: skip
    with pytest.raises(ValueError, match="expected one of"):
        kpi_names("weeks")


def test_a_kpi_added_later_takes_one_declaration():
    late = Kpi("late_km", float, "km", "Km again.", slot=m.EMPTY_KM, run=SUM,
               records=frozenset({"week"}), shown=("late km", "{late_km:.0f}"))  # fmt: skip
    kpis = (*KPIS, late)
    hour_class = m.hour_metrics_class(kpis)
    assert [f.name for f in dataclasses.fields(hour_class)][-1] == "late_km"
    assert [f.name for f in dataclasses.fields(m.episode_summary_class(kpis))][-1] == "late_km"
    assert kpi_names("week", kpis)[-1] == "late_km"
    assert "late_km" not in kpi_names("eval", kpis)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"type": str, "slot": 0}, "expected int or float"),
        ({"slot": 0, "derive": m.per_served(0)}, "one of slot, derive and of_hour"),
        ({}, "its run needs a formula"),
        ({"slot": 0, "run": "median"}, "expected one of"),
        ({"slot": 0, "records": frozenset({"weeks"})}, "records"),
        ({"slot": 0, "run": None, "records": frozenset({"week"})}, "no run value"),
    ],
)
def test_a_declaration_is_checked_when_made(arguments, message):
    values = {"name": "x", "type": float, "unit": "km", "doc": "X.", **arguments}
    with pytest.raises(ValueError, match=message):
        Kpi(**values)


def test_a_float_kpi_stored_before_it_existed_reads_as_nan_and_an_int_as_its_default():
    assert math.isnan(Kpi("x", float, "km", "X.", slot=0).record_default())
    assert Kpi("x", int, "legs", "X.", slot=0).record_default() is None
    assert Kpi("x", int, "legs", "X.", slot=0, default=-1).record_default() == -1


def test_the_rows_simulate_prints(hours):
    rows = dict(m.shown_rows(summarize(hours, 1000)))
    assert list(rows)[-4:] == ["wait cost", "empty-driving cost", "parking cost", "total cost"]
    assert rows["served"].endswith("%)") and rows["total cost"].startswith("$")


def test_the_made_classes_pickle_as_the_module_defines_them(hours):
    summary = summarize(hours, 1000)
    for value in (hours[2], summary):
        assert type(value).__module__ == "savmarl.sim.metrics"
        assert pickle.loads(pickle.dumps(value)) == value  # runs cross process boundaries
