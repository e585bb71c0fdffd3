"""The planner's view of the simulator: observations, action tables and masks, in numpy.

Everything an env or a policy needs to turn a `Simulator` into the study's decision problem,
kept free of gymnasium, pettingzoo and torch so every adapter shares one definition.

* **Observation** (3n, float32): for each zone its share of the coming hour's expected demand,
  its share of the fleet (vehicles parked there or on a leg ending there, busy or not), and its
  free parking as a share of its spaces (0 for a zone without spaces).
* **Actions**: an action table maps each zone's action index to a destination zone.
  ``"all"``: action j is zone j. ``"nearest"``: the zone's k nearest zones by travel time
  (averaged over the day), the zone itself first.
* **Mask**: a zone with no vehicle the decision could move (none due to drop a client there
  within the hour and, where the decision moves parked vehicles, none parked there) may only
  stay.
"""

from __future__ import annotations

import numpy as np

from savmarl.errors import ConfigError
from savmarl.scenario import Scenario
from savmarl.sim.simulator import Simulator
from savmarl.validation import check_integer
from savmarl.vocabulary import ACTION_KINDS


def nearest_zones(scenario: Scenario, k: int) -> np.ndarray:
    """(n, k) the k nearest zones of each zone by mean travel time, the zone itself first."""
    n = scenario.n_zones
    check_integer("k", k, 1, n, expected=f"an integer in 1..{n} (the number of zones)")
    mean_tt = scenario.travel_time_min.mean(axis=0).copy()
    np.fill_diagonal(mean_tt, -np.inf)  # the zone itself comes first, whatever its inner time
    return np.argsort(mean_tt, axis=1, kind="stable")[:, :k].astype(np.int64)


def action_table(scenario: Scenario, actions: str = "nearest", k: int = 4) -> np.ndarray:
    """(n, A) destination zone of each zone's action index."""
    if actions == "all":
        n = scenario.n_zones
        return np.tile(np.arange(n, dtype=np.int64), (n, 1))
    if actions == "nearest":
        return nearest_zones(scenario, k)
    raise ConfigError("actions", actions, f"one of {ACTION_KINDS}")


def stay_actions(table: np.ndarray) -> np.ndarray:
    """(n,) the action index by which each zone stays."""
    n = table.shape[0]
    stay = np.argmax(table == np.arange(n)[:, None], axis=1)
    return stay.astype(np.int64)


def action_mask(sim: Simulator, table: np.ndarray, parked: bool = True) -> np.ndarray:
    """(n, A) int8: 1 where the action is allowed this hour.

    A zone may name another zone only if the decision could move one of its vehicles: one due
    to drop a client there within the hour or, where the decision moves parked vehicles
    (``parked``), one parked there.
    """
    n, width = table.shape
    mask = np.zeros((n, width), np.int8)
    movable = sim.movable_vehicles(parked=parked) > 0
    mask[movable] = 1
    mask[np.arange(n), stay_actions(table)] = 1
    return mask


def to_destinations(
    table: np.ndarray, actions: np.ndarray, mask: np.ndarray
) -> tuple[np.ndarray, int]:
    """Destinations for the simulator, and how many actions were illegal.

    An action outside the table or not allowed by the mask falls back to "stay".
    """
    n, width = table.shape
    actions = np.asarray(actions)
    zones = np.arange(n)
    stay = stay_actions(table)
    valid = (actions >= 0) & (actions < width)
    chosen = np.where(valid, actions, stay).astype(np.int64)
    legal = valid & (mask[zones, chosen] == 1)
    chosen = np.where(legal, chosen, stay)
    return table[zones, chosen], int((~legal).sum())


def expected_demand_share(sim: Simulator) -> np.ndarray:
    """(n,) each zone's share of the coming hour's expected requests by origin."""
    origins = sim.scenario.demand_per_hour[sim.hour_of_week].sum(axis=1)
    total = origins.sum()
    return origins / total if total > 0 else np.zeros_like(origins)


def planner_observation(sim: Simulator) -> np.ndarray:
    """(3n,) float32 in [0, 1]: demand share, fleet share and free-parking share per zone."""
    scenario = sim.scenario
    spaces = scenario.parking_spaces
    free_share = np.divide(
        sim.free_parking(), spaces, out=np.zeros(scenario.n_zones), where=spaces > 0
    )
    fleet_share = sim.vehicles_per_zone() / scenario.fleet_size
    observation = np.concatenate([expected_demand_share(sim), fleet_share, free_share])
    # every entry is a share in [0, 1]; the clip only absorbs float rounding
    return np.clip(observation, 0.0, 1.0).astype(np.float32)
