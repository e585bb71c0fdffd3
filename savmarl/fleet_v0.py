"""``savmarl.fleet_v0``: the fleet env in PettingZoo's naming, parallel and AEC.

from savmarl import fleet_v0
env = fleet_v0.parallel_env(scenario="atlanta21", actions="nearest", k=4)
observations, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from savmarl.envs.core import EnvConfig, resolve_scenario
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.errors import ConfigError
from savmarl.scenario import Scenario
from savmarl.validation import check_flag


def parallel_env(
    scenario: str | Scenario = "atlanta21",
    centralised: bool = False,
    config: EnvConfig | None = None,
    max_cycles: int | None = None,
    **options: Any,
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The parallel env: zones as agents, or with ``centralised=True`` the study's one planner.

    ``options`` are the fields of `EnvConfig` (``actions``, ``k``, ``reward``, ``mask_mode``,
    ``episode_hours``, ``start_hour``, ``render_mode``), set over ``config`` if one is given.
    ``max_cycles`` is PettingZoo's name for ``episode_hours``; giving both, different, is an
    error. See `FleetParallelEnv` and `FleetPlannerParallelEnv` for spaces, rewards and infos.
    """
    check_flag("centralised", centralised)
    if max_cycles is not None:
        hours = options.setdefault("episode_hours", max_cycles)
        if hours != max_cycles:
            raise ConfigError(
                "max_cycles", max_cycles, f"the same as episode_hours={hours!r}, or left out"
            )
    env_config = EnvConfig.build(config, **options)
    view = FleetPlannerParallelEnv if centralised else FleetParallelEnv
    return view(resolve_scenario(scenario), env_config)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """The AEC form of `parallel_env` (same arguments), without PettingZoo's order checks."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC form of `parallel_env` (same arguments), wrapped in PettingZoo's order checks."""
    return parallel_to_aec(parallel_env(**kwargs))
