"""RL4AMOD's equal-distribution baseline (``equal_distribution``).

Each hour (or step) the planner asks for the same share of the idle fleet in every zone,
``1 / n``; the env's ``rebalance`` decision turns the shares into whole vehicles by largest
remainders and moves parked vehicles towards them at least empty km along the action table's
moves (`savmarl.envs.decisions.RebalanceFlow`). It reads nothing of the state: what it asks
for is the same every step, and what the flow moves depends only on where the idle vehicles
are.

Upstream (Tresca, Gammelli et al.) asks for ``floor(total / n)`` vehicles per zone of all the
vehicles available at the step, and solves its own min-time rebalancing LP; here the whole
idle fleet is shared out (the remainder to the zones with the lowest index), and the flow
minimises empty km, which on the RL4AMOD cities is their empty time at a constant speed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.policies.base import Policy, PolicyContext


class EqualDistributionPolicy(Policy):
    """The same desired share of the idle fleet in every zone, carried out by the env's flow."""

    name = "equal_distribution"
    decision = "rebalance"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        n = context.scenario.n_zones
        self._shares = np.full(n, 1.0 / n, np.float32)

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        return self._shares.copy()
