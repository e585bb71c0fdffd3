"""``savmarl.fleet_v0``: the fleet env in PettingZoo's naming, parallel and AEC.

from savmarl import fleet_v0
env = fleet_v0.parallel_env(scenario="atlanta21", actions="nearest", k=4)
observations, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from savmarl.envs.core import EnvConfig, resolve_scenario
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.scenario import Scenario
from savmarl.validation import check_flag


def parallel_env(
    scenario: str | Scenario = "atlanta21",
    centralised: bool = False,
    config: EnvConfig | None = None,
    **options: Any,
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The parallel env: zones as agents, or with ``centralised=True`` the study's one planner.

    ``options`` are the fields of `EnvConfig` (``actions``, ``k``, ``reward``, ``mask_mode``,
    ``episode_hours``, ``start_hour``, ``render_mode``), set over ``config`` if one is given.
    See `FleetParallelEnv` and `FleetPlannerParallelEnv` for spaces, rewards and infos.
    """
    check_flag("centralised", centralised)
    env_config = EnvConfig.build(config, **options)
    view = FleetPlannerParallelEnv if centralised else FleetParallelEnv
    return view(resolve_scenario(scenario), env_config)


def env(**kwargs):
    """The AEC form of `parallel_env` (same arguments), wrapped in PettingZoo's order checks."""
    return parallel_to_aec(parallel_env(**kwargs))
