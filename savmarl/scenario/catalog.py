"""Scenarios by name or by path: a built-in name first, then a scenario folder."""

from __future__ import annotations

import os
from pathlib import Path

from savmarl.errors import ScenarioError
from savmarl.scenario.builtins import BUILTIN_SCENARIOS, builtin_folder, get_builtin, list_scenarios
from savmarl.scenario.folder import MANIFEST, POLYGONS, read_scenario
from savmarl.scenario.model import Scenario


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A built-in scenario by name, or a scenario folder (or its ``scenario.toml``) by path.

    A built-in name wins over a folder of the same name in the working directory; write
    ``./NAME`` for the folder. Raises `ScenarioError` naming the file, field, row and value of
    the first problem found.
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENARIOS:
        return get_builtin(name_or_path)
    if not isinstance(name_or_path, (str, os.PathLike)) or not str(name_or_path):
        raise ScenarioError("scenario", name_or_path, "a built-in name or a path")
    path = Path(name_or_path)
    if not path.exists():
        raise ScenarioError(
            "scenario",
            str(name_or_path),
            f"a built-in scenario ({', '.join(list_scenarios())}) or the path of a scenario "
            f"folder or its {MANIFEST}",
        )
    return read_scenario(path)


def find_polygons(name_or_path: str | os.PathLike[str]) -> Path | None:
    """The ``zones.geojson`` of a built-in scenario or a scenario folder, if it has one."""
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENARIOS:
        folder = builtin_folder(name_or_path)
    else:
        path = Path(name_or_path)
        folder = path if path.is_dir() else path.parent
    if folder is None or not (folder / POLYGONS).is_file():
        return None
    return folder / POLYGONS
