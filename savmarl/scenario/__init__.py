"""Scenarios: the validated model, the folder format, the importer and the built-ins.

- `savmarl.scenario.model`: `Scenario` and `ValueOfTime`, frozen and validated;
- `savmarl.scenario.folder`: scenario folders on disk, read (`folder.read`) and written
  (`folder.write`);
- `savmarl.scenario.tables` and `savmarl.scenario.geometry`: the readers both the folder format
  and the importer use;
- `savmarl.scenario.importer`: scenarios from a city's trip records, read by
  `savmarl.scenario.trips`;
- `savmarl.scenario.rl4amod`: scenarios from RL4AMOD's city files;
- `savmarl.scenario.builtins`: ``atlanta21``, and every scenario folder shipped in its
  ``data/``;
- `savmarl.scenario.catalog`: a scenario by built-in name or by path.
"""

from savmarl.scenario.builtins import BUILTIN_SCENARIOS, builtin_folder, get_builtin, list_scenarios
from savmarl.scenario.catalog import find_polygons, load_scenario
from savmarl.scenario.folder import read_scenario, save_scenario
from savmarl.scenario.geometry import ZonePolygons, read_polygons
from savmarl.scenario.model import (
    DAY_NAMES,
    HOURS_PER_DAY,
    HOURS_PER_WEEK,
    MAX_COUNT,
    Scenario,
    ValueOfTime,
    proportional_placement,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "DAY_NAMES",
    "HOURS_PER_DAY",
    "HOURS_PER_WEEK",
    "MAX_COUNT",
    "Scenario",
    "ValueOfTime",
    "ZonePolygons",
    "builtin_folder",
    "find_polygons",
    "get_builtin",
    "list_scenarios",
    "load_scenario",
    "proportional_placement",
    "read_polygons",
    "read_scenario",
    "save_scenario",
]
