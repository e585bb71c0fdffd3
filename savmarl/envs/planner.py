"""The planner's view of the simulator: observations, action tables and masks, in numpy.

Everything an env or a policy needs to turn a `Simulator` into the study's decision problem,
kept free of gymnasium, pettingzoo and torch so every adapter shares one definition.

* **Observation** ``"study"`` (3n, float32): for each zone its share of the coming step's
  expected demand, its share of the fleet (vehicles parked there or on a leg ending there, busy
  or not), and its free parking as a share of its spaces (0 for a zone without spaces).
  ``"extended"`` (6n + 5, float32): the channels of `EXTENDED_CHANNELS`, n entries each, then
  the clock of `CLOCK_FEATURES`; see `extended_observation`. ``"forecast"``
  ((7 + 2 `FORECAST_STEPS`) n + 5, float32): the extended channels, then the vehicles free and
  the requests expected in each zone over the next `FORECAST_STEPS` steps and each zone's
  relative fare; see `forecast_observation`.
* **Actions**: an action table maps each zone's action index to a destination zone.
  ``"all"``: action j is zone j. ``"nearest"``: the zone's k nearest zones by travel time
  (averaged over the day), the zone itself first.
* **Mask**: a zone with no vehicle the decision could move (none due to drop a client there
  within the step and, where the decision moves parked vehicles, none parked there) may only
  stay.

Everything is the coming step's (`Simulator.step_minutes`; an hour at the default).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
FORECAST_STEPS = 6
"""How many coming steps the forecast observation looks ahead (RL4AMOD's graph features look
six steps ahead)."""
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


def forecast_observation(sim: Simulator) -> np.ndarray:
    """((7 + 2 `FORECAST_STEPS`) n + 5,) float32: the extended observation's six channels, then
    per zone, for each of the next ``H = FORECAST_STEPS`` steps (k = 1 .. H, step 1 the coming
    one):

    * ``free_by_step_k``: vehicles free there by the end of step k, in units of
      `vehicle_unit`: parked there now, idle ones driving there (they are free on arrival), and
      those due to drop a client there by then (a vehicle driving to a pick-up is counted
      nowhere: when it frees up depends on its client);
    * ``requests_step_k``: the scenario's expected requests of step k by origin, in units of
      `vehicle_unit`: the rate of the hour step k lies in times ``step_minutes / 60``;

    then ``relative_fare``: the expected fare of a request from the zone in the coming step as
    a multiple of the scenario's mean fare over the coming step's requests (0 for a zone with
    no request then, and everywhere on a scenario without fares); then the clock.

    Everything is what the simulator's state and the scenario's rates say now, never the
    clients still to come, so the observation can be played as it is by a deployed policy.
    It gives a learner the timing of supply and demand that `flow_mpc`'s plan over the coming
    hours sees.
    """
    scenario = sim.scenario
    n = scenario.n_zones
    unit = vehicle_unit(scenario)
    extended = extended_observation(sim)
    s = sim.state
    state, zone = s.vehicle_state, s.vehicle_zone
    step = sim.step_minutes
    # the step (0 .. H - 1) by whose end each vehicle is free; H where it is later or unknown
    due = np.full(len(state), FORECAST_STEPS, dtype=np.int64)
    due[(state == PARKED) | (state == CRUISING) | (state == RELOCATING)] = 0
    serving = state == IN_SERVICE
    remaining = s.vehicle_float[serving, LEG_END] - sim.time_min
    # due before the end of step k + 1 (the extended observation's "incoming" is step 1's)
    due[serving] = np.clip(np.floor(remaining / step), 0, FORECAST_STEPS).astype(np.int64)
    counted = due < FORECAST_STEPS
    cells = due[counted] * n + zone[counted]
    by_step = np.bincount(cells, minlength=FORECAST_STEPS * n).reshape(FORECAST_STEPS, n)
    free_by = np.cumsum(by_step, axis=0) / unit
    per_hour = sim.steps_per_hour
    ahead = (sim.step_index + np.arange(FORECAST_STEPS)) // per_hour
    hours = (sim.start_hour + ahead) % HOURS_PER_WEEK
    requests = scenario.demand_per_hour[hours].sum(axis=2) * (step / 60) / unit
    fares = relative_fares(scenario, sim.hour_of_week)
    parts = [extended[: 6 * n], free_by.ravel(), requests.ravel(), fares, extended[6 * n :]]
    return np.concatenate(parts).astype(np.float32)


def relative_fares(scenario: Scenario, hour_of_week: int) -> np.ndarray:
    """(n,) the expected fare of a request from each zone in hour ``hour_of_week``, over the
    mean fare of all that hour's requests; 0 where a zone has none, and everywhere without
    fares."""
    n = scenario.n_zones
    fares = scenario.fare_per_trip
    rates = scenario.demand_per_hour[hour_of_week]
    total = float(rates.sum())
    if fares is None or total <= 0:
        return np.zeros(n)
    earned = rates * fares[hour_of_week % 24]
    mean = float(earned.sum()) / total
    if mean <= 0:
        return np.zeros(n)
    origins = rates.sum(axis=1)
    per_origin = np.divide(earned.sum(axis=1), origins, out=np.zeros(n), where=origins > 0)
    return per_origin / mean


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


def forecast_bounds(scenario: Scenario, step_minutes: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of `forecast_observation` on ``scenario`` at steps of ``step_minutes``: the
    extended bounds, at most the fleet (n units) free by any step, the busiest origin-hour's
    requests in any step, and the largest relative fare of any hour."""
    n = scenario.n_zones
    low, high = extended_bounds(scenario, step_minutes)
    busiest = high[5 * n]  # the extended observation's bound on a step's expected requests
    top_fare = max(float(relative_fares(scenario, hour).max()) for hour in range(HOURS_PER_WEEK))
    ahead_high = np.concatenate(
        [np.full(FORECAST_STEPS * n, float(n)), np.full(FORECAST_STEPS * n, busiest),
         np.full(n, top_fare)]
    )  # fmt: skip
    low = np.concatenate([low[: 6 * n], np.zeros(len(ahead_high)), low[6 * n :]])
    high = np.concatenate([high[: 6 * n], ahead_high, high[6 * n :]])
    return low.astype(np.float32), high.astype(np.float32)


def study_bounds(scenario: Scenario, step_minutes: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of `planner_observation`: every entry is a share in [0, 1]."""
    size = 3 * scenario.n_zones
    return np.zeros(size, np.float32), np.ones(size, np.float32)


@dataclass(frozen=True)
class ObservationKind:
    """One of `OBSERVATIONS`: how the simulator is observed, the bounds, and the layout."""

    observe: Callable[[Simulator], np.ndarray]
    bounds: Callable[[Scenario, int], tuple[np.ndarray, np.ndarray]]
    per_zone: int
    """Entries per zone, blocks of n entries that come first."""
    clock: bool
    """Whether `CLOCK_FEATURES` close it."""


OBSERVATION_KINDS = {
    "study": ObservationKind(planner_observation, study_bounds, 3, clock=False),
    "extended": ObservationKind(
        extended_observation, extended_bounds, len(EXTENDED_CHANNELS), clock=True
    ),
    "forecast": ObservationKind(
        forecast_observation, forecast_bounds, len(EXTENDED_CHANNELS) + 2 * FORECAST_STEPS + 1,
        clock=True,
    ),
}  # fmt: skip
"""Each of `OBSERVATIONS` by name."""


def observation_size(n_zones: int, observation: str) -> int:
    """Length of the global observation of kind ``observation`` for ``n_zones`` zones."""
    check_choice("observation", observation, OBSERVATIONS)
    kind = OBSERVATION_KINDS[observation]
    return kind.per_zone * n_zones + (len(CLOCK_FEATURES) if kind.clock else 0)


def observation_bounds(
    scenario: Scenario, observation: str, step_minutes: int = 60
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the global observation of kind ``observation`` at steps of
    ``step_minutes``."""
    check_choice("observation", observation, OBSERVATIONS)
    return OBSERVATION_KINDS[observation].bounds(scenario, step_minutes)


def global_observation(sim: Simulator, observation: str) -> np.ndarray:
    """The global observation of kind ``observation`` (see `OBSERVATIONS`)."""
    return OBSERVATION_KINDS[observation].observe(sim)
