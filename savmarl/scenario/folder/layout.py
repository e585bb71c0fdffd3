"""What a scenario folder holds: its files, the manifest's keys, the tables' columns and units.

Shared by the reader (`savmarl.scenario.folder.read`) and the writer
(`savmarl.scenario.folder.write`); ``docs/scenario-format.md`` documents them.
"""

from __future__ import annotations

import math

FORMAT = "savmarl.scenario"
FORMAT_VERSION = 1
MANIFEST = "scenario.toml"
ZONES = "zones.csv"
POLYGONS = "zones.geojson"
NPZ = "arrays.npz"
DEMAND_CSV = "demand.csv"
TRAVEL_TIME_CSV = "travel_time.csv"
DISTANCE_CSV = "distance.csv"
FARES_CSV = "fares.csv"
EMPTY_TRAVEL_TIME_CSV = "empty_travel_time.csv"
OPTIONAL_CSV_ARRAY_FILES = (FARES_CSV, EMPTY_TRAVEL_TIME_CSV)
"""The long CSV files of the optional arrays (``arrays = "csv"``); absent: the field's default."""
CSV_ARRAY_FILES = (DEMAND_CSV, TRAVEL_TIME_CSV, DISTANCE_CSV, *OPTIONAL_CSV_ARRAY_FILES)
NEIGHBOURS = "neighbours.csv"
"""Optional: the zones' neighbour graph (a source's graph, such as RL4AMOD's topology), kept
beside the scenario for graph networks and plots; it does not restrict moves."""
FORMAT_FILES = frozenset({MANIFEST, ZONES, POLYGONS, NPZ, NEIGHBOURS, *CSV_ARRAY_FILES})

UNITS = {"time": "min", "distance": "km", "money": "USD"}
"""The only units a scenario file may declare: savmarl converts nothing silently."""
ARRAY_FORMS = ("npz", "csv")
REQUIRED_KEYS = (
    "format",
    "format_version",
    "name",
    "arrays",
    "fleet_size",
    "energy_cost_per_km",
    "max_wait_min",
    "units",
    "value_of_time",
)
OPTIONAL_KEYS = (
    "description",
    "max_pickup_min",
    "version",
    "vehicle_cost_per_min",
    "start_hour",
    "reference_step_minutes",
)
SCALAR_DEFAULTS = {"vehicle_cost_per_min": 0.0, "start_hour": 0, "reference_step_minutes": 60}
"""The optional scalar fields with their defaults: a manifest without one reads as the default
(and saving writes one only where it differs, so older folders save to the same bytes)."""
DEFAULT_MAX_PICKUP_MIN = math.inf
"""The pick-up radius of a scenario file that predates the field: any distance, as before."""
VALUE_OF_TIME_KEYS = ("distribution", "median", "sigma")
ZONE_COLUMNS = (
    "id",
    "name",
    "x_km",
    "y_km",
    "parking_spaces",
    "parking_fee_per_hour",
    "initial_vehicles",
)
DEMAND_COLUMNS = ("hour_of_week", "origin_id", "destination_id", "trips_per_hour")
TRAVEL_TIME_COLUMNS = ("hour_of_day", "origin_id", "destination_id", "minutes")
DISTANCE_COLUMNS = ("origin_id", "destination_id", "km")
FARE_COLUMNS = ("hour_of_day", "origin_id", "destination_id", "dollars")
EMPTY_TRAVEL_TIME_COLUMNS = ("hour_of_day", "origin_id", "destination_id", "minutes")
NEIGHBOUR_COLUMNS = ("origin_id", "destination_id")
NPZ_ARRAYS = ("travel_time_min", "distance_km", "demand_per_hour")
OPTIONAL_NPZ_ARRAYS = ("fare_per_trip", "empty_travel_time_min")
"""Arrays ``arrays.npz`` may hold besides `NPZ_ARRAYS`; absent: the scenario has none (None)."""
OPTIONAL_CSV = {
    "fare_per_trip": (FARES_CSV, FARE_COLUMNS),
    "empty_travel_time_min": (EMPTY_TRAVEL_TIME_CSV, EMPTY_TRAVEL_TIME_COLUMNS),
}
"""Each optional array's long CSV file and its columns."""
ALL_HOURS = "*"

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "FORMAT_FILES",
    "MANIFEST",
    "POLYGONS",
    "UNITS",
]
