"""Small shipped adapters for clients that want the same env in another layout.

`RLlibMaskLayout` gives RLlib's action-masking module the observation keys it reads::

    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from savmarl import fleet_v0
    from savmarl.envs import RLlibMaskLayout

    env = ParallelPettingZooEnv(RLlibMaskLayout(fleet_v0.parallel_env(mask_mode="dict")))

It imports nothing of RLlib: it is a PettingZoo parallel env like the one it wraps.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from pettingzoo import ParallelEnv

from savmarl.envs.decisions import decision_mode, decisions_where
from savmarl.errors import ConfigError

RLLIB_OBSERVATION_KEY = "observations"
"""The key under which RLlib's ``ActionMaskingTorchRLModule`` expects the observation."""


class RLlibMaskLayout(ParallelEnv):
    """A savmarl parallel env whose Dict observations read ``{"observations", "action_mask"}``.

    savmarl's Dict observations are ``{"observation", "action_mask"}``, the layout of
    PettingZoo and TorchRL; RLlib's action-masking example module (``ActionMaskingTorchRLModule``)
    wants the observation under ``"observations"``. This wrapper renames that one key, in the
    spaces and in every observation; masks, rewards, infos and everything else pass through.
    The wrapped env must have ``mask_mode="dict"`` and a discrete decision (``"destination"``).
    """

    def __init__(self, env: ParallelEnv) -> None:
        config = getattr(env, "config", None)
        if config is None or config.mask_mode != "dict":
            mode = getattr(config, "mask_mode", None)
            raise ConfigError("mask_mode", mode, "'dict': RLlib reads masks from observations")
        if not decision_mode(config.decision).discrete:
            discrete = " or ".join(repr(name) for name in decisions_where("discrete"))
            raise ConfigError(
                "decision", config.decision, f"{discrete}: RLlib masks discrete actions only"
            )
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self.metadata = env.metadata
        self.render_mode = env.render_mode
        self._observation_spaces = {
            agent: self._rename_space(env.observation_space(agent))
            for agent in self.possible_agents
        }

    @staticmethod
    def _rename_space(space: spaces.Dict) -> spaces.Dict:
        return spaces.Dict(
            {RLLIB_OBSERVATION_KEY: space["observation"], "action_mask": space["action_mask"]}
        )

    @staticmethod
    def _rename(observations: dict[str, dict]) -> dict[str, dict]:
        return {
            agent: {RLLIB_OBSERVATION_KEY: obs["observation"], "action_mask": obs["action_mask"]}
            for agent, obs in observations.items()
        }

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    @property
    def state_space(self) -> spaces.Space:
        return self.env.state_space

    def state(self) -> Any:
        return self.env.state()

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return self._rename(observations), infos

    def step(self, actions: dict[str, Any]):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        self.agents = list(self.env.agents)
        return self._rename(observations), rewards, terminations, truncations, infos

    def render(self, *args: Any, **kwargs: Any) -> Any:
        # RLlib's ParallelPettingZooEnv calls render with an argument PettingZoo's does not take
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    @property
    def unwrapped(self) -> ParallelEnv:
        return self.env.unwrapped
