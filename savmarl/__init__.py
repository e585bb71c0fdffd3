"""savmarl: shared autonomous vehicle fleets as a multi-agent RL environment.

Importing savmarl registers the planner env with Gymnasium as ``savmarl/FleetPlanner-v0``, so
``gymnasium.make``, ``gymnasium.make_vec`` and ``gymnasium.register_envs(savmarl)`` need nothing
else. The entry point is a string: the envs load only when one is made.
"""

import gymnasium

from savmarl.errors import ConfigError, SavmarlError, ScenarioError
from savmarl.scenario import Scenario, ValueOfTime, load_scenario
from savmarl.vocabulary import PLANNER_ID

__version__ = "0.1.0"

if PLANNER_ID not in gymnasium.registry:
    gymnasium.register(id=PLANNER_ID, entry_point="savmarl.envs.gym_planner:FleetPlannerEnv")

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
