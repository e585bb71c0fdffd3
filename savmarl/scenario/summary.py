"""Facts about a scenario for people: what `savmarl scenario show` prints."""

from __future__ import annotations

from typing import Any

import numpy as np

from savmarl.scenario.model import DAY_NAMES, HOURS_PER_DAY, Scenario


def _hour_label(hour_of_week: int) -> str:
    day, hour = divmod(hour_of_week, HOURS_PER_DAY)
    return f"{DAY_NAMES[day]} {hour:02d}:00-{hour + 1:02d}:00"


def scenario_summary(scenario: Scenario) -> dict[str, Any]:
    """A JSON-ready summary: zones, fleet, demand per day of week, peak hour, parking."""
    per_hour = scenario.trips_per_hour_of_week()
    peak = int(np.argmax(per_hour))
    origins = scenario.demand_per_hour.sum(axis=(0, 2)) / 7
    demand = scenario.demand_per_hour
    total = demand.sum()
    mean_km = float((demand * scenario.distance_km).sum() / total) if total else 0.0
    zones = [
        {
            "index": i,
            "id": scenario.zone_ids[i],
            "name": scenario.zone_names[i],
            "centroid_km": [float(c) for c in scenario.centroids_km[i]],
            "parking_spaces": int(scenario.parking_spaces[i]),
            "parking_fee_per_hour": float(scenario.parking_fee_per_hour[i]),
            "initial_vehicles": int(scenario.initial_vehicles[i]),
            "trips_per_day_from": float(origins[i]),
        }
        for i in range(scenario.n_zones)
    ]
    vot = scenario.value_of_time
    return {
        "name": scenario.name,
        "version": scenario.version,
        "description": scenario.description,
        "zones": scenario.n_zones,
        "fleet_size": scenario.fleet_size,
        "trips_per_day": dict(zip(DAY_NAMES, map(float, scenario.trips_per_day()), strict=True)),
        "peak_hour": {
            "hour_of_week": peak,
            "label": _hour_label(peak),
            "trips": float(per_hour[peak]),
        },
        "mean_trip_min": scenario.mean_trip_time_min(),
        "mean_trip_km": mean_km,
        "parking_spaces": int(scenario.parking_spaces.sum()),
        "parking_fee_per_hour": {
            "min": float(scenario.parking_fee_per_hour.min()),
            "max": float(scenario.parking_fee_per_hour.max()),
        },
        "value_of_time": {
            "distribution": vot.distribution,
            "median": vot.median,
            "sigma": vot.sigma,
            "mean": vot.mean,
        },
        "energy_cost_per_km": scenario.energy_cost_per_km,
        "max_wait_min": scenario.max_wait_min,
        "max_pickup_min": scenario.max_pickup_min,
        "fare_per_trip": _range(scenario.fare_per_trip, demand),
        "empty_travel_time_min": _range(scenario.empty_travel_time_min),
        "vehicle_cost_per_min": scenario.vehicle_cost_per_min,
        "start_hour": scenario.start_hour,
        "reference_step_minutes": scenario.reference_step_minutes,
        "zone_table": zones,
    }


def _range(table: np.ndarray | None, demand: np.ndarray | None = None) -> dict | None:
    """The smallest and largest entry of an optional (24, n, n) table; for fares, of the zone
    pairs and hours with demand. None where the scenario has no such table."""
    if table is None:
        return None
    if demand is not None:
        used = demand.reshape(7, HOURS_PER_DAY, *demand.shape[1:]).sum(axis=0) > 0
        table = table[used] if used.any() else table
    return {"min": float(table.min()), "max": float(table.max())}


def _protocol_lines(summary: dict[str, Any]) -> list[str]:
    """A line on fares, empty-leg times, driving cost and the source protocol, for a scenario
    that has any of them (none otherwise: such a scenario's report reads as before)."""
    fares, empty = summary.get("fare_per_trip"), summary.get("empty_travel_time_min")
    cost, start = summary.get("vehicle_cost_per_min", 0.0), summary.get("start_hour", 0)
    step = summary.get("reference_step_minutes", 60)
    if fares is None and empty is None and cost == 0 and start == 0 and step == 60:
        return []
    parts = [f"fares ${fares['min']:.2f}-${fares['max']:.2f}" if fares else "no fares"]
    if empty:
        parts.append(f"empty legs {empty['min']:.1f}-{empty['max']:.1f} min")
    parts.append(f"driving ${cost:g}/vehicle-min")
    day, hour = divmod(start, HOURS_PER_DAY)
    parts.append(f"episodes from {DAY_NAMES[day]} {hour:02d}:00 in {step}-minute steps")
    return ["; ".join(parts)]


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a short text report with a zone table."""
    days = "  ".join(f"{d} {v:,.0f}" for d, v in summary["trips_per_day"].items())
    fee = summary["parking_fee_per_hour"]
    vot = summary["value_of_time"]
    peak = summary["peak_hour"]
    version = f" version {summary['version']}" if summary["version"] else ""
    lines = [
        f"{summary['name']}{version}: {summary['zones']} zones, {summary['fleet_size']:,} SAVs, "
        f"{summary['parking_spaces']:,} parking spaces (${fee['min']:.2f}-${fee['max']:.2f}/h)",
        f"trips per day: {days}",
        f"peak hour: {peak['label']} with {peak['trips']:,.0f} trips",
        f"mean trip: {summary['mean_trip_min']:.1f} min, {summary['mean_trip_km']:.1f} km",
        f"value of time: {vot['distribution']}, median ${vot['median']:.2f}/h "
        f"(mean ${vot['mean']:.2f}/h); energy ${summary['energy_cost_per_km']:.3f}/km; "
        f"patience {summary['max_wait_min']:.0f} min; pick-up radius "
        f"{summary['max_pickup_min']:.0f} min",
    ]
    lines += _protocol_lines(summary)
    lines += [
        "",
        f"{'idx':>3} {'id':>5}  {'name':<22} {'x km':>7} {'y km':>7} {'spaces':>6} "
        f"{'$/h':>6} {'SAVs':>5} {'trips/day':>9}",
    ]
    for z in summary["zone_table"]:
        x, y = z["centroid_km"]
        lines.append(
            f"{z['index']:>3} {z['id']:>5}  {z['name'][:22]:<22} {x:>7.2f} {y:>7.2f} "
            f"{z['parking_spaces']:>6} {z['parking_fee_per_hour']:>6.2f} "
            f"{z['initial_vehicles']:>5} {z['trips_per_day_from']:>9,.0f}"
        )
    return "\n".join(lines)
