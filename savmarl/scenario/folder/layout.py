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
CSV_ARRAY_FILES = (DEMAND_CSV, TRAVEL_TIME_CSV, DISTANCE_CSV)
FORMAT_FILES = frozenset({MANIFEST, ZONES, POLYGONS, NPZ, *CSV_ARRAY_FILES})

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
OPTIONAL_KEYS = ("description", "max_pickup_min", "version")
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
NPZ_ARRAYS = ("travel_time_min", "distance_km", "demand_per_hour")
ALL_HOURS = "*"

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "FORMAT_FILES",
    "MANIFEST",
    "POLYGONS",
    "UNITS",
]
