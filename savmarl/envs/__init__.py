"""Thin adapters over the simulator: the PettingZoo parallel env and the one-agent planner.

``import savmarl`` registers the planner with Gymnasium as ``savmarl/FleetPlanner-v0``.
"""

from __future__ import annotations

from savmarl.envs.core import (
    METRIC_NAMES,
    METRIC_PREFIX,
    ZONE_COUNTS,
    ZONE_PREFIX,
    EnvConfig,
    FleetCore,
    metrics_from_info,
)
from savmarl.envs.gym_planner import FleetPlannerEnv
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.envs.wrappers import RLlibMaskLayout
from savmarl.vocabulary import PLANNER_ID

__all__ = [
    "METRIC_NAMES",
    "METRIC_PREFIX",
    "PLANNER_ID",
    "ZONE_COUNTS",
    "ZONE_PREFIX",
    "RLlibMaskLayout",
    "metrics_from_info",
    "EnvConfig",
    "FleetCore",
    "FleetParallelEnv",
    "FleetPlannerEnv",
    "FleetPlannerParallelEnv",
]
