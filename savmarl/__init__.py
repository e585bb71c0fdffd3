"""savmarl: shared autonomous vehicle fleets as a multi-agent RL environment."""

from savmarl.errors import ConfigError, SavmarlError, ScenarioError
from savmarl.scenario import Scenario, ValueOfTime, load_scenario

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "SavmarlError",
    "Scenario",
    "ScenarioError",
    "ValueOfTime",
    "__version__",
    "load_scenario",
]
