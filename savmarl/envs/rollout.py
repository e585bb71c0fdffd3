"""Run a policy on a scenario through the planner env: what `savmarl simulate` does."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from savmarl.envs.core import EnvConfig, FleetCore, metrics_from_info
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
    """The metrics of one run's steps (hours at the default step) and their summary."""

    hours: list[HourMetrics]
    summary: EpisodeSummary
    weekly_rewards: list[float]
    """Sum of the study's per-step rewards over each simulated week (the last one shorter
    where the run is not a whole number of weeks)."""
    illegal_actions: int
    """Actions the policy chose outside its mask (applied as "stay")."""


@dataclass(frozen=True)
class Episode:
    """What one episode of a policy on the planner env gave."""

    hours: list[HourMetrics]
    """One entry per step."""
    reward: float
    """Sum of the env's rewards."""
    illegal_actions: int


def play_episode(
    env: FleetPlannerParallelEnv,
    policy: PlannerPolicy,
    env_seed: int,
    policy_seed: int,
    on_step: Callable[[FleetCore], None] | None = None,
) -> Episode:
    """Reset ``env`` and ``policy`` with their seeds and play one whole episode.

    ``on_step``, where given, sees the env's core after each step (a flow map's tally reads
    the step's relocations and waits from its simulator)."""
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
        if on_step is not None:
            on_step(env.core)
    return Episode(hours, reward, illegal)


def run_seeds(seed: int | None) -> tuple[int, int]:
    """The env's and the policy's seeds, both derived from one run seed."""
    env_seed, policy_seed = np.random.SeedSequence(seed).spawn(2)
    return int(env_seed.generate_state(1)[0]), int(policy_seed.generate_state(1)[0])


def policy_env_config(
    policy: PlannerPolicy | type,
    config: EnvConfig | None,
    episode_hours: int | None,
    **options: Any,
) -> EnvConfig:
    """The planner env a policy (or its class) runs on: ``config`` with ``options``, the
    policy's decision and observation (where it names them), the mask in the info and
    episodes of ``episode_hours`` hours (None: the config's own length, e.g. a protocol's
    ``episode_steps``; an hour count that a set ``episode_steps`` contradicts is an error)."""
    default = EnvConfig().decision  # a config that names no decision takes the policy's
    decision = getattr(policy, "decision", default)
    env_config = EnvConfig.build(config, **options)
    if env_config.decision not in (default, decision):
        raise ConfigError("decision", env_config.decision, f"{decision!r}, the policy's own")
    observation = getattr(policy, "observation", env_config.observation)
    length = {}
    if episode_hours is not None:
        steps = episode_hours * env_config.steps_per_hour
        if env_config.episode_steps not in (None, steps):
            raise ConfigError(
                "episode_steps", env_config.episode_steps,
                f"left out, or {steps}: the run plays {episode_hours} hours",
            )  # fmt: skip
        length = {"episode_hours": episode_hours}
    return env_config.replace(
        decision=decision, observation=observation, mask_mode="info", **length
    )


def run_policy(
    scenario: Scenario,
    policy: PlannerPolicy,
    *,
    weeks: int | None = 1,
    seed: int | None = 0,
    config: EnvConfig | None = None,
    **options: Any,
) -> RunResult:
    """Simulate ``weeks`` weeks continuously under ``policy`` and summarise them.

    The env is the planner view of ``config`` with ``options`` (fields of `EnvConfig`) set;
    the run decides its own ``mask_mode`` (the info) and, unless ``weeks`` is None (one
    episode of the config's own length, e.g. a protocol's 20 steps), its length.
    ``RunResult.hours`` holds one entry per step.
    """
    if weeks is not None:
        check_integer("weeks", weeks, 1)
    hours = None if weeks is None else weeks * HOURS_PER_WEEK
    env_config = policy_env_config(policy, config, hours, **options)
    env_seed, policy_seed = run_seeds(seed)
    env = FleetPlannerParallelEnv(scenario, env_config)
    episode = play_episode(env, policy, env_seed, policy_seed)
    steps = episode.hours
    per_week = HOURS_PER_WEEK * env_config.steps_per_hour
    # a week's steps each; a run that is not a whole number of weeks ends on a shorter one
    weekly = [
        sum(h.paper_reward for h in steps[start : start + per_week])
        for start in range(0, len(steps), per_week)
    ]
    summary = summarize(steps, scenario.fleet_size, env_config.step_minutes)
    return RunResult(steps, summary, weekly, episode.illegal_actions)
