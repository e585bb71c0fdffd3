"""Trained learners as policies: loaded from a checkpoint, acting greedily."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from savmarl.policies.algorithms import algorithm
from savmarl.policies.base import Policy, PolicyContext
from savmarl.policies.checkpoint import load_trained


class TrainedPolicy(Policy):
    """A trained network from ``context.checkpoint``: the one its run chose on validation
    weeks where it chose one, its last otherwise (`savmarl.policies.checkpoint.load_trained`).

    It acts greedily: the DQNs take each zone's best allowed action, REINFORCE and PPO their
    policy's mode (a Dirichlet's mean under the Box decisions). It reads the observation and
    runs the env under the decision its run learnt on. `of` gives the class of one algorithm,
    which ``make_policy`` builds.
    """

    algorithm: ClassVar[str] = ""

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        self.learner, self.observation, self.decision = load_trained(
            context.checkpoint, self.algorithm, context.action_table, context.scenario
        )

    @classmethod
    @functools.cache
    def of(cls, name: str) -> type[TrainedPolicy]:
        """The policy class of algorithm ``name``'s checkpoints."""
        label = algorithm(name).label.replace(" ", "")
        return type(f"{label}Policy", (cls,), {"name": name, "algorithm": name})

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        return self.learner.greedy(observation, action_mask)
