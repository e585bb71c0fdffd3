"""Reference policies that need no training."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.envs.planner import stay_actions
from savmarl.policies.base import Policy, PolicyContext


class StayPolicy(Policy):
    """Every zone keeps its free vehicles: no relocation at all."""

    name = "stay"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        self._stay = stay_actions(context.action_table)

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        return self._stay.copy()


class RandomPolicy(Policy):
    """Each zone picks uniformly among its allowed actions."""

    name = "random"

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        # a uniform key per action, masked out where illegal; argmax picks a uniform legal one
        keys = self.rng.random(action_mask.shape)
        return np.argmax(np.where(action_mask == 1, keys, -1.0), axis=1).astype(np.int64)
