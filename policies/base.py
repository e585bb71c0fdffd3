"""What every savmarl policy is: observations and masks in, the zones' joint action out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from savmarl.scenario import Scenario


@dataclass(frozen=True, eq=False)
class PolicyContext:
    """What a policy may know before the first step: the scenario and the action table."""

    scenario: Scenario
    action_table: np.ndarray
    """(n, A) destination zone of each zone's action index (see `savmarl.envs.planner`)."""
    checkpoint: str | None = None
    """Where a trained policy's weights are; unused by the others."""


class Policy(ABC):
    """Maps the planner's view of an hour to the zones' joint action, in the form of its
    `decision`: one action index per zone (``"destination"``), weights over each zone's choices
    (``"distribution"``) or each zone's desired share of the idle fleet (``"rebalance"``).

    ``observation`` is the global state of kind `observation` (the study's (3n,) state for the
    baselines), ``action_mask`` the (n, A) int8 mask and ``info`` the env's info of the previous
    step (flat: ``info["zone_movable"]`` and the other per-zone counts, ``info["hour_of_week"]``;
    see docs/envs.md). Policies draw randomness only from the generator made in `reset`.
    """

    name: str = ""
    decision: str = "destination"
    """What `act` returns: (n,) action indices (``"destination"``), (n, A) weights over the
    zones' choices (``"distribution"``) or (n,) desired shares of the idle fleet
    (``"rebalance"``); the env runs under this decision (`savmarl.envs.decisions`)."""
    observation: str = "study"
    """The observation `act` reads (`savmarl.vocabulary.OBSERVATIONS`); the rollout runs the
    env in it. The baselines read the study's shares; a learned policy the one it learnt on."""
    needs_what_if: bool = False
    """True for a planner that simulates its candidate plans: the rollout then sets
    ``what_if`` to the env's `FleetCore.what_if`."""

    def __init__(self, context: PolicyContext) -> None:
        self.context = context
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; seeds the policy's own generator."""
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        """The coming hour's joint action, in the form of `decision` (see the class)."""
