"""Run a policy on a scenario through the planner env: what `savmarl simulate` does."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from savmarl.envs.core import EnvConfig, metrics_from_info
from savmarl.envs.parallel import FleetPlannerParallelEnv
from savmarl.errors import ConfigError
from savmarl.scenario import HOURS_PER_WEEK, Scenario
from savmarl.sim import EpisodeSummary, HourMetrics, summarize
from savmarl.validation import check_integer


class PlannerPolicy(Protocol):
    """Anything with ``reset(seed)`` and ``act(observation, action_mask, info) -> actions``."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray: ...


@dataclass(frozen=True)
class RunResult:
    """Hourly metrics of one run and their summary."""

    hours: list[HourMetrics]
    summary: EpisodeSummary
    weekly_rewards: list[float]
    """Sum of the study's hourly rewards over each simulated week."""
    illegal_actions: int
    """Actions the policy chose outside its mask (applied as "stay")."""


@dataclass(frozen=True)
class Episode:
    """What one episode of a policy on the planner env gave."""

    hours: list[HourMetrics]
    reward: float
    """Sum of the env's hourly rewards."""
    illegal_actions: int


def play_episode(
    env: FleetPlannerParallelEnv, policy: PlannerPolicy, env_seed: int, policy_seed: int
) -> Episode:
    """Reset ``env`` and ``policy`` with their seeds and play one whole episode."""
    observations, infos = env.reset(seed=env_seed)
    policy.reset(policy_seed)
    if getattr(policy, "needs_what_if", False):
        policy.what_if = env.core.what_if
    if getattr(policy, "needs_simulator", False):
        policy.simulator = env.core.sim  # a planner that reads the state (flow_mpc)
    hours: list[HourMetrics] = []
    reward = 0.0
    illegal = 0
    while env.agents:
        info = infos["planner"]
        action = policy.act(observations["planner"], np.stack(info[env.core.mask_key]), info)
        observations, rewards, _, _, infos = env.step({"planner": action})
        reward += rewards["planner"]
        illegal += infos["planner"]["illegal_actions"]
        hours.append(metrics_from_info(infos["planner"]))
    return Episode(hours, reward, illegal)


def run_seeds(seed: int | None) -> tuple[int, int]:
    """The env's and the policy's seeds, both derived from one run seed."""
    env_seed, policy_seed = np.random.SeedSequence(seed).spawn(2)
    return int(env_seed.generate_state(1)[0]), int(policy_seed.generate_state(1)[0])


def policy_env_config(
    policy: PlannerPolicy | type, config: EnvConfig | None, episode_hours: int, **options: Any
) -> EnvConfig:
    """The planner env a policy (or its class) runs on: ``config`` with ``options``, the
    policy's decision and observation (where it names them), the mask in the info and
    ``episode_hours`` steps."""
    default = EnvConfig().decision  # a config that names no decision takes the policy's
    decision = getattr(policy, "decision", default)
    env_config = EnvConfig.build(config, **options)
    if env_config.decision not in (default, decision):
        raise ConfigError("decision", env_config.decision, f"{decision!r}, the policy's own")
    observation = getattr(policy, "observation", env_config.observation)
    return env_config.replace(
        decision=decision,
        observation=observation,
        mask_mode="info",
        episode_hours=episode_hours,
    )


def run_policy(
    scenario: Scenario,
    policy: PlannerPolicy,
    *,
    weeks: int = 1,
    seed: int | None = 0,
    config: EnvConfig | None = None,
    **options: Any,
) -> RunResult:
    """Simulate ``weeks`` weeks continuously under ``policy`` and summarise them.

    The env is the planner view of ``config`` with ``options`` (fields of `EnvConfig`) set;
    the run decides its own ``episode_hours`` (``weeks`` weeks) and ``mask_mode`` (the info).
    """
    check_integer("weeks", weeks, 1)
    env_config = policy_env_config(policy, config, weeks * HOURS_PER_WEEK, **options)
    env_seed, policy_seed = run_seeds(seed)
    env = FleetPlannerParallelEnv(scenario, env_config)
    episode = play_episode(env, policy, env_seed, policy_seed)
    hours = episode.hours
    weekly = [
        sum(h.paper_reward for h in hours[w * HOURS_PER_WEEK : (w + 1) * HOURS_PER_WEEK])
        for w in range(weeks)
    ]
    return RunResult(hours, summarize(hours, scenario.fleet_size), weekly, episode.illegal_actions)
