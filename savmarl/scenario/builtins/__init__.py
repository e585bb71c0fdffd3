"""Built-in scenarios, by name.

``get_builtin("atlanta21")`` builds a scenario once and then returns the cached object;
scenarios are frozen with read-only arrays, so sharing one is safe. ``atlanta21`` is built in
closed form. Every scenario folder under ``data/`` registers itself under its folder's name
(``manhattan61`` and RL4AMOD's ten cities, built by `build_rl4amod`, are such folders), so a
new real-data city needs its folder and nothing else. ``data/rl4amod/`` holds no scenario:
it is RL4AMOD's calibrated parameters and licence, which its importer reads.
"""

from __future__ import annotations

import functools
import types
from collections.abc import Callable, Mapping
from pathlib import Path

from savmarl.errors import ScenarioError
from savmarl.scenario.builtins.atlanta21 import build_atlanta21
from savmarl.scenario.folder import MANIFEST, read_scenario
from savmarl.scenario.model import Scenario

DATA_DIR = Path(__file__).parent / "data"
"""Where built-in scenarios shipped as scenario folders live, one folder per name."""

BUILTIN_CODE: Mapping[str, Callable[[], Scenario]] = {"atlanta21": build_atlanta21}
"""The built-in scenarios that are built in code rather than read from a shipped folder."""


def _shipped_folders() -> dict[str, Callable[[], Scenario]]:
    folders = sorted(p for p in DATA_DIR.iterdir() if (p / MANIFEST).is_file())
    return {folder.name: functools.partial(read_scenario, folder) for folder in folders}


BUILTIN_SCENARIOS: Mapping[str, Callable[[], Scenario]] = types.MappingProxyType(
    {**_shipped_folders(), **BUILTIN_CODE}
)
"""Read-only map from a built-in scenario's name to the function that builds it."""

__all__ = ["BUILTIN_SCENARIOS", "DATA_DIR", "builtin_folder", "get_builtin", "list_scenarios"]


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(BUILTIN_SCENARIOS)


def get_builtin(name: str) -> Scenario:
    """The built-in scenario called ``name``, built on first use and cached.

    Raises `ScenarioError` for an unknown name.
    """
    if not isinstance(name, str) or name not in BUILTIN_SCENARIOS:
        raise ScenarioError("scenario", name, "one of: " + ", ".join(list_scenarios()))
    return _build(name)


def builtin_folder(name: str) -> Path | None:
    """The shipped scenario folder of a built-in scenario, or None if it is built in code."""
    folder = DATA_DIR / name
    return folder if name in BUILTIN_SCENARIOS and folder.is_dir() else None


@functools.cache  # lru_cache without a size limit
def _build(name: str) -> Scenario:
    return BUILTIN_SCENARIOS[name]()
