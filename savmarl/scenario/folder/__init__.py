"""Scenario folders: the on-disk scenario format, read (`read`) and written (`write`).

A scenario on disk is a folder (documented in ``docs/scenario-format.md``)::

    scenario.toml      manifest: scalar fields, declared units, which array form is used
    zones.csv          id, name, x_km, y_km, parking_spaces, parking_fee_per_hour, initial_vehicles
    arrays.npz         travel_time_min, distance_km, demand_per_hour     (arrays = "npz")
    demand.csv         hour_of_week, origin_id, destination_id, trips_per_hour   (arrays = "csv")
    travel_time.csv    hour_of_day, origin_id, destination_id, minutes
    distance.csv       origin_id, destination_id, km
    fares.csv          optional: hour_of_day, origin_id, destination_id, dollars   (csv)
    empty_travel_time.csv  optional: hour_of_day, origin_id, destination_id, minutes (csv)
    neighbours.csv     optional: origin_id, destination_id, the zones' neighbour graph
    zones.geojson      optional zone polygons, used only for plotting

The modules: `layout` (the files, keys and columns), `read` (`read_scenario`, every check) and
`write` (`save_scenario`).
"""

from savmarl.scenario.folder.layout import (
    FORMAT,
    FORMAT_FILES,
    FORMAT_VERSION,
    MANIFEST,
    POLYGONS,
    UNITS,
)
from savmarl.scenario.folder.read import read_neighbours, read_scenario
from savmarl.scenario.folder.write import save_scenario

__all__ = [
    "FORMAT",
    "FORMAT_FILES",
    "FORMAT_VERSION",
    "MANIFEST",
    "POLYGONS",
    "UNITS",
    "read_neighbours",
    "read_scenario",
    "save_scenario",
]
