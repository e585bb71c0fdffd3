"""The planner's view of the simulator: observations, action tables and masks, in numpy.

Everything an env or a policy needs to turn a `Simulator` into the study's decision problem,
kept free of gymnasium, pettingzoo and torch so every adapter shares one definition.

* **Observation** ``"study"`` (3n, float32): for each zone its share of the coming step's
  expected demand, its share of the fleet (vehicles parked there or on a leg ending there, busy
  or not), and its free parking as a share of its spaces (0 for a zone without spaces).
  ``"extended"`` (6n + 5, float32): the channels of `EXTENDED_CHANNELS`, n entries each, then
  the clock of `CLOCK_FEATURES`; see `extended_observation`.
* **Actions**: an action table maps each zone's action index to a destination zone.
  ``"all"``: action j is zone j. ``"nearest"``: the zone's k nearest zones by travel time
  (averaged over the day), the zone itself first.
* **Mask**: a zone with no vehicle the decision could move (none due to drop a client there
  within the step and, where the decision moves parked vehicles, none parked there) may only
  stay.

Everything is the coming step's (`Simulator.step_minutes`; an hour at the default).
"""

from __future__ import annotations

import numpy as np

from savmarl.errors import ConfigError
from savmarl.scenario import HOURS_PER_WEEK, Scenario
from savmarl.sim.simulator import Simulator
from savmarl.sim.state import CRUISING, IN_SERVICE, LEG_END, PARKED, RELOCATING
from savmarl.validation import check_choice, check_integer
from savmarl.vocabulary import ACTION_KINDS, OBSERVATIONS

EXTENDED_CHANNELS = (
    "idle", "incoming", "busy", "queued", "free_parking", "expected_requests",
)  # fmt: skip
"""The per-zone blocks of the extended observation, n entries each, in this order."""
CLOCK_FEATURES = (
    "hour_of_day_sin", "hour_of_day_cos", "hour_of_week_sin", "hour_of_week_cos", "weekend",
)  # fmt: skip
"""The global entries that close the extended observation."""
WEEKEND_START = 5 * 24
"""Hour of week at which the weekend starts (hour 0 is Monday 00:00)."""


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
    """(n, A) int8: 1 where the action is allowed this step.

    A zone may name another zone only if the decision could move one of its vehicles: one due
    to drop a client there within the step or, where the decision moves parked vehicles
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
    """(n,) each zone's share of the coming step's expected requests by origin (the step lies
    in one hour, so it is the share of that hour's)."""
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


def vehicle_unit(scenario: Scenario) -> float:
    """The extended observation's unit of counts: the fleet's mean per zone, fleet / n.

    A count of 1.0 is as many vehicles (or clients) as a zone would hold with the fleet spread
    evenly, so supply and demand read on one scale on any city.
    """
    return scenario.fleet_size / scenario.n_zones


def extended_observation(sim: Simulator) -> np.ndarray:
    """(6n + 5,) float32: the channels of `EXTENDED_CHANNELS`, then `CLOCK_FEATURES`.

    Per zone, in units of `vehicle_unit` except free parking:

    * ``idle``: vehicles parked there now;
    * ``incoming``: vehicles that will be free there within the coming step: idle ones driving
      there (cruising to a space or relocating) and those due to drop a client there;
    * ``busy``: the other vehicles, with a client or driving to one, by where their current
      leg ends. idle + incoming + busy over all zones is the fleet, n units;
    * ``queued``: clients waiting unassigned, by origin;
    * ``free_parking``: free spaces as a share of the zone's spaces, in [0, 1] (0 without any);
    * ``expected_requests``: the scenario's expected requests of the coming step, by origin:
      the rate of the hour it lies in times ``step_minutes / 60``.

    The clock is the coming step's start: the time of day and of week in hours (minutes
    counted as fractions of an hour) as sin and cos of their angle on the 24-hour and 168-hour
    circle, and 1.0 on Saturday and Sunday (else 0.0).
    """
    scenario = sim.scenario
    n = scenario.n_zones
    unit = vehicle_unit(scenario)
    s = sim.state
    state, zone = s.vehicle_state, s.vehicle_zone
    idle_moving = (state == CRUISING) | (state == RELOCATING)
    step = sim.step_minutes
    dropping = (state == IN_SERVICE) & (s.vehicle_float[:, LEG_END] < sim.time_min + step)
    incoming_vehicle = idle_moving | dropping
    busy_vehicle = ~incoming_vehicle & (state != PARKED)
    spaces = scenario.parking_spaces
    free_share = np.divide(sim.free_parking(), spaces, out=np.zeros(n), where=spaces > 0)
    hour = sim.hour_of_week
    # the step's start in hours of week: a step starts at a whole hour plus whole minutes
    clock_hours = hour + (sim.time_min % 60) / 60
    day_angle = 2 * np.pi * (clock_hours % 24) / 24
    week_angle = 2 * np.pi * clock_hours / HOURS_PER_WEEK
    clock = [
        np.sin(day_angle), np.cos(day_angle), np.sin(week_angle), np.cos(week_angle),
        float(hour >= WEEKEND_START),
    ]  # fmt: skip
    parts = [
        sim.parked_per_zone() / unit,
        np.bincount(zone[incoming_vehicle], minlength=n) / unit,
        np.bincount(zone[busy_vehicle], minlength=n) / unit,
        sim.queued_per_zone() / unit,
        np.clip(free_share, 0.0, 1.0),  # a share; the clip only absorbs float rounding
        scenario.demand_per_hour[hour].sum(axis=1) * (step / 60) / unit,
        np.asarray(clock),
    ]
    return np.concatenate(parts).astype(np.float32)


def extended_bounds(scenario: Scenario, step_minutes: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of `extended_observation` on ``scenario`` at steps of ``step_minutes``,
    entry by entry.

    Vehicle counts are at most the whole fleet, n units; queued clients have no bound; the
    expected requests are at most the scenario's busiest origin-hour's share of one step.
    """
    n = scenario.n_zones
    unit = vehicle_unit(scenario)
    busiest = float(scenario.demand_per_hour.sum(axis=2).max()) * (step_minutes / 60) / unit
    low = np.concatenate([np.zeros(6 * n), [-1.0, -1.0, -1.0, -1.0, 0.0]])
    high = np.concatenate(
        [np.full(3 * n, float(n)), np.full(n, np.inf), np.ones(n), np.full(n, busiest),
         np.ones(5)]
    )  # fmt: skip
    return low.astype(np.float32), high.astype(np.float32)


def observation_size(n_zones: int, observation: str) -> int:
    """Length of the global observation of kind ``observation`` for ``n_zones`` zones."""
    check_choice("observation", observation, OBSERVATIONS)
    return 3 * n_zones if observation == "study" else 6 * n_zones + len(CLOCK_FEATURES)


def observation_bounds(
    scenario: Scenario, observation: str, step_minutes: int = 60
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the global observation of kind ``observation`` at steps of
    ``step_minutes``."""
    check_choice("observation", observation, OBSERVATIONS)
    if observation == "study":
        size = 3 * scenario.n_zones
        return np.zeros(size, np.float32), np.ones(size, np.float32)
    return extended_bounds(scenario, step_minutes)


def global_observation(sim: Simulator, observation: str) -> np.ndarray:
    """The global observation of kind ``observation`` (see `OBSERVATIONS`)."""
    if observation == "study":
        return planner_observation(sim)
    return extended_observation(sim)
