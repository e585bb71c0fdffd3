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
from savmarl.envs.protocols import apply_protocol
from savmarl.errors import ConfigError
from savmarl.scenario import Scenario
from savmarl.validation import check_flag, check_integer


def parallel_env(
    scenario: str | Scenario = "atlanta21",
    centralised: bool = False,
    config: EnvConfig | None = None,
    max_cycles: int | None = None,
    protocol: str | None = None,
    **options: Any,
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The parallel env: zones as agents, or with ``centralised=True`` the study's one planner.

    ``options`` are the fields of `EnvConfig` (``actions``, ``k``, ``reward``, ``mask_mode``,
    ``step_minutes``, ``episode_hours``, ``episode_steps``, ``start_hour``, ``matching``,
    ``patience``, ``render_mode``, ...), set over ``config`` if one is given. ``protocol``
    names a preset of options (`savmarl.envs.protocols.PROTOCOLS`, e.g. ``"rl4amod"``); an
    option it sets may not be given another value (`apply_protocol`). ``max_cycles`` is
    PettingZoo's name for the episode's steps; giving it with another length is an error.
    See `FleetParallelEnv` and `FleetPlannerParallelEnv` for spaces, rewards and infos.
    """
    check_flag("centralised", centralised)
    city = resolve_scenario(scenario)
    env_config = apply_protocol(protocol, city, config, options)
    if max_cycles is not None:
        env_config = with_max_cycles(env_config, max_cycles)
    view = FleetPlannerParallelEnv if centralised else FleetParallelEnv
    return view(city, env_config)


def with_max_cycles(config: EnvConfig, max_cycles: int) -> EnvConfig:
    """``config`` with episodes of ``max_cycles`` steps, where it leaves the length at its
    default; a config that sets another length is an error."""
    check_integer("max_cycles", max_cycles, 1)
    if max_cycles == config.steps_per_episode:
        return config
    default = EnvConfig()
    if (config.episode_steps, config.episode_hours) != (None, default.episode_hours):
        raise ConfigError(
            "max_cycles", max_cycles,
            f"the episode's steps ({config.steps_per_episode}, as episode_hours/episode_steps "
            "set them), or left out",
        )  # fmt: skip
    if config.step_minutes == default.step_minutes:  # hourly: as episode_hours, as always
        return config.replace(episode_hours=max_cycles)
    return config.replace(episode_steps=max_cycles)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """The AEC form of `parallel_env` (same arguments), without PettingZoo's order checks."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC form of `parallel_env` (same arguments), wrapped in PettingZoo's order checks."""
    return parallel_to_aec(parallel_env(**kwargs))
