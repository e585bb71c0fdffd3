"""Trained learners as policies: loaded from a checkpoint, acting greedily."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.envs.planner import observation_size
from savmarl.errors import ConfigError
from savmarl.policies.base import Policy, PolicyContext
from savmarl.policies.checkpoint import (
    load_checkpoint,
    restore_learner,
    saved_observation,
    use_selected_network,
)
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner


class LearnedPolicy(Policy):
    """A DQN, Double DQN or REINFORCE network from ``context.checkpoint``: the one its run
    chose on validation weeks where it chose one, its last otherwise.

    DQNs take each zone's best allowed action; REINFORCE takes each zone's most probable one.
    """

    algorithm = ""

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        if context.checkpoint is None:
            raise ConfigError(
                "checkpoint", None, f"a checkpoint path for policy {self.name!r} (savmarl train)"
            )
        saved = load_checkpoint(context.checkpoint)
        config = LearnerConfig.from_dict({**saved["config"], "device": "cpu"})
        if config.algorithm != self.algorithm:
            raise ConfigError(
                "checkpoint", str(context.checkpoint), f"a {self.algorithm} checkpoint, "
                f"not {config.algorithm}",
            )  # fmt: skip
        n, width = context.action_table.shape
        if (saved["n_zones"], saved["n_actions"]) != (n, width):
            raise ConfigError(
                "checkpoint", str(context.checkpoint),
                f"a network for {n} zones x {width} actions, not {saved['n_zones']} x "
                f"{saved['n_actions']} (check --scenario, --actions and --k)",
            )  # fmt: skip
        self.observation = saved_observation(saved)
        state_dim = observation_size(n, self.observation)
        self.learner = make_learner(n, width, config, state_dim)
        restore_learner(context.checkpoint, saved, self.learner)
        use_selected_network(context.checkpoint, saved, self.learner)
        self.learner.network.eval()

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        return self.learner.greedy(observation, action_mask)


class DQNPolicy(LearnedPolicy):
    """A trained DQN."""

    name = algorithm = "dqn"


class DoubleDQNPolicy(LearnedPolicy):
    """A trained Double DQN."""

    name = algorithm = "ddqn"


class ReinforcePolicy(LearnedPolicy):
    """A trained REINFORCE policy."""

    name = algorithm = "reinforce"


class VDNPolicy(LearnedPolicy):
    """A trained VDN: each zone's best allowed action by its own head."""

    name = algorithm = "vdn"
