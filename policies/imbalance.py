"""The study's baseline: relocation by zone imbalance, after Fagnant & Kockelman (2014).

Each hour, every zone's imbalance compares its share of the fleet with its share of demand::

    imbalance_i = (fleet share_i - demand share_i) / demand share_i

Both shares come from the planner's observation (`savmarl.envs.planner`):

* **fleet share**: vehicles parked in the zone or on a leg ending there, busy or not, over the
  fleet;
* **demand share**: the zone's share of the coming hour's *expected* requests by origin, taken
  from the scenario's demand rates. This is what a planner can know when it decides. Last
  hour's observed requests would be a noisier estimate of the same thing (a Poisson draw of
  it, and an hour late).

A zone with no expected demand has no ratio. It counts as in surplus (+inf) when it holds
vehicles, since none of them is wanted there, and as balanced (0) when it holds none. Nothing
is ever divided by zero.

Zones whose imbalance is past a threshold (10% by default) on either side are candidates:
*surplus* zones (imbalance >= +10%) and *deficit* zones (imbalance <= -10%). Zones inside the
band stay. Two rules pick the direction:

* ``rule="deficit"`` (the default, registered as ``imbalance``): surplus zones send their
  vehicles towards deficit zones, as Fagnant & Kockelman's block balancing does. Deficit and
  balanced zones stay.
* ``rule="literal"`` (registered as ``imbalance_literal``): the study's text read literally,
  in which zones with imbalance >= +10% are the destinations. The text names only the
  destinations; the senders are taken to be the deficit zones, so the two rules differ only in
  direction.

Each sending zone draws one destination among the candidates it can reach: those in its row
of the action table (for ``"nearest"``, its k nearest zones) and allowed by the mask. The draw
uses the policy's own generator. A candidate's weight is the size of its imbalance in fleet
share, ``|demand share - fleet share|``: the share of the fleet it lacks (deficit rule) or holds
in excess (literal rule). Using the share gap rather than the ratio keeps a large zone that
lacks 5% of the fleet ahead of a small zone that lacks 0.5%, although both may be at -100%.
``weighting="uniform"`` draws uniformly instead, the study's "randomly" read literally. A zone
with no candidate within reach stays.

The rule works on shares and a relative threshold, never on vehicle counts. Fagnant's own code
uses an absolute threshold (``max(5, free SAVs / 250)``), and rebalancing targets rounded to whole
vehicles stop all relocation in a small fleet. Here a fleet of three still relocates.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.envs.planner import stay_actions
from savmarl.errors import ConfigError
from savmarl.policies.base import Policy, PolicyContext
from savmarl.validation import check_number

RULES = ("deficit", "literal")
WEIGHTINGS = ("gap", "uniform")


def zone_imbalance(fleet_share: np.ndarray, demand_share: np.ndarray) -> np.ndarray:
    """(n,) (fleet share - demand share) / demand share.

    A zone without expected demand gets +inf if it holds vehicles and 0 if it holds none.
    """
    fleet_share = np.asarray(fleet_share, dtype=float)
    demand_share = np.asarray(demand_share, dtype=float)
    has_demand = demand_share > 0
    ratio = np.divide(
        fleet_share - demand_share,
        demand_share,
        out=np.zeros_like(fleet_share),
        where=has_demand,
    )
    return np.where(~has_demand & (fleet_share > 0), np.inf, ratio)


class ImbalancePolicy(Policy):
    """Fagnant & Kockelman's imbalance relocation on the study's hourly decisions.

    Args:
        context: the scenario and the action table.
        rule: ``"deficit"`` (surplus zones send to deficit zones) or ``"literal"`` (deficit
            zones send to surplus zones, the study's text read literally).
        threshold: the relative imbalance past which a zone is a candidate (0.1 = 10%).
        weighting: ``"gap"`` (weight by the imbalance in fleet share) or ``"uniform"``.
    """

    name = "imbalance_destination"

    def __init__(
        self,
        context: PolicyContext,
        *,
        rule: str = "deficit",
        threshold: float = 0.1,
        weighting: str = "gap",
    ) -> None:
        super().__init__(context)
        if rule not in RULES:
            raise ConfigError("rule", rule, f"one of {RULES}")
        if weighting not in WEIGHTINGS:
            raise ConfigError("weighting", weighting, f"one of {WEIGHTINGS}")
        # at 0 a balanced zone would be both a sender and a destination
        check_number("threshold", threshold, 0, open_low=True)
        self.rule = rule
        self.threshold = float(threshold)
        self.weighting = weighting
        self._stay = stay_actions(context.action_table)

    def candidates(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Senders, destinations (both (n,) bool) and each destination's weight (n,)."""
        n = self.context.scenario.n_zones
        demand_share = np.asarray(observation[:n], dtype=float)
        fleet_share = np.asarray(observation[n : 2 * n], dtype=float)
        imbalance = zone_imbalance(fleet_share, demand_share)
        surplus = imbalance >= self.threshold
        deficit = imbalance <= -self.threshold
        senders, targets = (surplus, deficit) if self.rule == "deficit" else (deficit, surplus)
        if self.weighting == "uniform":
            weight = targets.astype(float)
        else:
            weight = np.where(targets, np.abs(demand_share - fleet_share), 0.0)
        return senders, targets, weight

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        table = self.context.action_table
        senders, targets, weight = self.candidates(observation)
        actions = self._stay.copy()
        for zone in np.flatnonzero(senders):
            destinations = table[zone]
            # reachable candidates: in the zone's action row, allowed now, not the zone itself
            allowed = (action_mask[zone] == 1) & targets[destinations] & (destinations != zone)
            w = np.where(allowed, weight[destinations], 0.0)
            total = w.sum()
            if total > 0:
                actions[zone] = self.rng.choice(len(w), p=w / total)
        return actions


class LiteralImbalancePolicy(ImbalancePolicy):
    """`ImbalancePolicy` with ``rule="literal"``: surplus zones are the destinations."""

    name = "imbalance_literal"

    def __init__(
        self, context: PolicyContext, *, threshold: float = 0.1, weighting: str = "gap"
    ) -> None:
        super().__init__(context, rule="literal", threshold=threshold, weighting=weighting)
