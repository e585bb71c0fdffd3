"""savmarl: shared autonomous vehicle fleets as a multi-agent RL environment.

Importing savmarl registers the planner env with Gymnasium as ``savmarl/FleetPlanner-v0``, so
``gymnasium.make``, ``gymnasium.make_vec`` and ``gymnasium.register_envs(savmarl)`` need nothing
else. The entry point is a string: the envs load only when one is made. Where Gymnasium is not
imported yet, the id is registered the moment it is: a program that never uses Gymnasium, as the
``savmarl`` command's start-up, does not wait for it (docs/performance.md, "Start-up").
"""

import importlib.abc
import importlib.util
import sys
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

from savmarl.errors import ConfigError, SavmarlError, ScenarioError
from savmarl.scenario import Scenario, ValueOfTime, load_scenario
from savmarl.vocabulary import PLANNER_ID

__version__ = "0.1.0"


def _register(gymnasium: ModuleType) -> None:
    if PLANNER_ID not in gymnasium.registry:
        gymnasium.register(id=PLANNER_ID, entry_point="savmarl.envs.gym_planner:FleetPlannerEnv")


class _RegisteringLoader(importlib.abc.Loader):
    """Gymnasium's own loader, registering the planner id once Gymnasium has run."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        _register(module)

    def __getattr__(self, name: str) -> Any:
        # everything else (get_source, get_resource_reader, ...) is the loader's own
        return getattr(self._loader, name)


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: hands Gymnasium's spec over with `_RegisteringLoader`, once."""

    def find_spec(
        self, name: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)  # the one import it waits for, found as it would be
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


if "gymnasium" in sys.modules:
    _register(sys.modules["gymnasium"])
elif not any(isinstance(finder, _RegisterOnImport) for finder in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnImport())

__all__ = [
    "PLANNER_ID",
    "ConfigError",
    "SavmarlError",
    "Scenario",
    "ScenarioError",
    "ValueOfTime",
    "__version__",
    "load_scenario",
]
