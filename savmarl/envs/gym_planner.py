"""The study's single planner as a Gymnasium env, registered as ``savmarl/FleetPlanner-v0``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from savmarl.envs.core import EnvConfig, FleetCore, resolve_scenario
from savmarl.envs.protocols import apply_protocol
from savmarl.errors import ConfigError
from savmarl.scenario import Scenario


class FleetPlannerEnv(gym.Env):
    """One planner decides every zone's relocation destination each step.

    The Gymnasium form of `savmarl.envs.parallel.FleetPlannerParallelEnv`: same core, same
    dynamics, reward and info. Takes a scenario, and an `EnvConfig` or its fields as keyword
    arguments (``mask_mode`` is always ``"info"``). Observation: the global state of
    ``observation`` (the study's ``Box(0, 1, (3n,), float32)``, the extended (6n + 5,) or the
    forecast (19n + 5,) Box);
    action ``MultiDiscrete([A] * n)``. The mask comes in three forms: ``info["action_mask"]``
    holds one (A,) int8 mask per zone, the tuple ``action_space.sample(mask=...)`` takes;
    ``info["action_mask_array"]`` is the same as one (n, A) int8 array, which vector envs batch;
    `action_masks` returns it flattened to (n * A,) bool for sb3-contrib's ``MaskablePPO``.
    The rest of the info is flat and numeric, with the same keys at reset and every step
    (`savmarl.envs.core.FleetCore.info`; the step's metrics are ``info["metric_<name>"]``).
    Each step simulates ``step_minutes``; episodes end by truncation after
    ``config.steps_per_episode`` steps. ``protocol`` names a preset of options
    (`savmarl.envs.protocols`), as for `savmarl.fleet_v0.parallel_env`.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Scenario = "atlanta21",
        config: EnvConfig | None = None,
        protocol: str | None = None,
        **options: Any,
    ) -> None:
        # the observation is a Box, so the mask can only travel in the info
        if options.get("mask_mode", "info") != "info":
            raise ConfigError("mask_mode", options["mask_mode"], "'info' (the mask is in the info)")
        city = resolve_scenario(scenario)
        config = apply_protocol(protocol, city, config, {**options, "mask_mode": "info"})
        self.config = config
        self.core = FleetCore(city, config)
        self.render_mode = config.render_mode
        self.observation_space = self.core.state_space()
        self.action_space = self.core.planner_action_space()

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.core.reset(self.np_random, self.config.steps_per_episode)
        return self.core.global_observation(), self._with_mask(self.core.reset_info())

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        reward, info, done = self.core.step(self.core.planner_actions(action))
        observation = self.core.global_observation()
        return observation, float(reward), False, bool(done), self._with_mask(info)

    def action_masks(self) -> np.ndarray:
        """(n * A,) bool mask of the coming step, zone by zone: what ``MaskablePPO`` reads."""
        return self.core.flat_mask()

    def _with_mask(self, info: dict[str, Any]) -> dict[str, Any]:
        mask = self.core.mask()
        info[self.core.mask_key] = tuple(mask.copy())
        info[self.core.mask_key + "_array"] = mask.copy()
        return info

    def render(self) -> np.ndarray | None:
        return self.core.render()

    def close(self) -> None:
        self.core.close()
