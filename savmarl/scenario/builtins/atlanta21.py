"""The built-in ``atlanta21`` scenario: a synthetic 21-zone Atlanta-like metro.

The study this stands in for ("Deep Reinforcement Learning for Shared Autonomous Vehicles (SAV)
Fleet Management") used a 21-zone Atlanta layout whose data is not public. It is built in closed
form (no randomness); each figure is a named constant below, taken from a named source where one
exists and otherwise an assumption, all documented in ``docs/scenarios/atlanta21.md``.

Layout: one downtown core zone, an inner ring of 6 zones at 4.5 km and an outer suburban ring of
14 zones at alternately 10 and 12 km, about 1,000 km2 in all. Zones are numbered core first, then
each ring clockwise from north.
"""

from __future__ import annotations

import math

import numpy as np

from savmarl.errors import ScenarioError
from savmarl.scenario.model import HOURS_PER_DAY, Scenario, ValueOfTime, proportional_placement

NAME = "atlanta21"

# ---------------------------------------------------------------------------------- geography
# Synthetic zones with plausible Atlanta-area names, each ring listed clockwise from north.
CORE_NAMES = ("Downtown",)
INNER_NAMES = (
    "Midtown", "Druid Hills", "East Atlanta", "Lakewood", "West End", "West Midtown",
)  # fmt: skip
OUTER_NAMES = (
    "Buckhead", "Dunwoody", "Chamblee", "Decatur", "Stone Mountain", "Lithonia", "Forest Park",
    "Hartsfield-Jackson", "College Park", "East Point", "Mableton", "Smyrna", "Marietta",
    "Sandy Springs",
)  # fmt: skip
RING_LABELS = ("core", "inner", "outer")
INNER_RADIUS_KM = 4.5  # dense intown districts, well inside the I-285 beltway
OUTER_RADII_KM = (10.0, 12.0)  # alternating near and far suburbs: the metro spans ~30 km
ZONE_AREA_KM2 = (9.0, 25.0, 60.0)  # core, inner, outer; about 1,000 km2 in all
INTRA_ZONE_LENGTH_FACTOR = 0.5  # a trip inside a zone is ~half the side of a square zone
DETOUR_FACTOR = 1.3  # road distance / straight-line distance, typical of US metro road networks

# ---------------------------------------------------------------------------------- travel time
# Average road speed (km/h, freeways and arterials) by hour of day the leg starts: free-flowing
# at night, congested in the 7-9 and 16-19 peaks. Used every day of the week.
ROAD_SPEED_KMH = (
    75, 75, 75, 75, 75, 68, 62, 40, 40, 52, 62, 62,  # 00-11: night, AM peak at 7-9
    60, 60, 62, 56, 40, 37, 40, 52, 62, 68, 72, 75,  # 12-23: lunch, PM peak at 16-19
)  # fmt: skip
STREET_SPEED_FACTOR = 0.6  # city streets run at 0.6 x road speed: ~22-24 km/h at peak, 45 at night
CORE_STREET_KM = 3.0  # a leg to or from the core drives its last or first 3 km on core streets;
#                       a trip inside any zone runs wholly on city streets
ACCESS_EGRESS_MIN = 2.0  # kerbside pick-up and drop-off added to every trip

# ---------------------------------------------------------------------------------- demand
VERSION = "2"
"""The calibration's version, shown by ``savmarl scenario show`` and in its docs. Version 1 had
symmetric non-commute trips and a job-heavy core; version 2 takes trip purposes, their timing
and the location of jobs from the sources named below. ``build_atlanta21(version="1")`` still
builds version 1, so its results can be reproduced."""
VERSIONS = ("1", "2")
WEEKDAY_TRIPS = 30_000.0  # expected requests per weekday; the rates are scaled to it exactly
WEEKEND_TRIP_RATIO = 0.75  # a weekend day carries ~75% of a weekday's trips
# Trip purposes (BTS, Journal of Transportation and Statistics 6(1), paper 2, table 1, from
# NHTS person trips): 73.4% of trips have one end at home; work is the attraction of 12.0% of
# intrazonal and 22.3% of interzonal trips, about 20% at this city's mix.
HOME_BASED_SHARE = 0.734
COMMUTE_SHARE = 0.20  # home-based work: half to work in the morning, half home in the evening
# Where people live, per km2 by ring (core, inner, outer). Assumed: the City of Atlanta averages
# about 1,440 residents/km2 (2020 census: 498,715 on 347 km2); intown districts are denser,
# the suburbs inside and around I-285 lighter.
RESIDENTS_PER_KM2 = (2500.0, 2000.0, 1000.0)
# Where jobs are (Brookings, Kneebone 2013, "Job Sprawl Stalls"): 9.9% of metro Atlanta's jobs
# lie within 3 miles of downtown and 25.5% between 3 and 10 miles (64.6% beyond, outside this
# city). The core and the inner ring stand for the first band, the suburbs for the second.
JOBS_WITHIN_3_MI_PCT = 9.9
JOBS_3_TO_10_MI_PCT = 25.5
CORE_SHARE_OF_INTOWN_JOBS = 0.5  # assumed: Downtown holds half of the jobs within 3 miles
DETERRENCE_KM = 4.0  # gravity deterrence exp(-d / 4 km): most trips are local or intown
INTRA_ZONE_FACTOR = 1.0  # trips inside a zone follow the same gravity law as the others
# Hour-of-day shares (hour, share) of the commute to work and the commute home.
TO_WORK_HOURS = ((6, 0.15), (7, 0.40), (8, 0.35), (9, 0.10))
TO_HOME_HOURS = ((15, 0.10), (16, 0.25), (17, 0.35), (18, 0.25), (19, 0.05))
# Home-based other trips (errands, shopping, leisure) leave home by the NHTS all-purpose
# departure profile and come back after a dwell; Fagnant & Kockelman (2014) schedule a return
# for 78% of outbound trips. The dwell's hour shares are assumed (a mean of 2.2 hours).
DWELL_HOURS = ((1, 0.35), (2, 0.30), (3, 0.20), (4, 0.15))
NHTS_PROFILE_PCT = (
    0.25, 0.10, 0.06, 0.09, 0.40, 1.14, 3.12, 7.22, 7.02, 7.91, 8.45, 8.76,
    8.36, 7.34, 7.25, 7.48, 7.25, 6.50, 4.64, 2.91, 2.08, 0.98, 0.46, 0.25,
)  # fmt: skip
# Weekend trips: a later, flatter day centred on early afternoon, home-based as on weekdays
# but with no commute.
WEEKEND_CENTRE_H = 14.0  # clock time of the weekend peak
WEEKEND_SPREAD_H = 4.0  # standard deviation of the bell, hours
WEEKEND_FLOOR = 0.03  # night-time floor relative to the peak hour (late-night outings)

# ---------------------------------------------------------------------------------- fleet & costs
# Parking for the fleet by ring (core, inner, outer): scarce and dear downtown, roomy in suburbs.
PARKING_SPACES = (40, 100, 250)
PARKING_FEE_PER_HOUR = (6.0, 2.5, 0.5)
FLEET_SIZE = 1000
# US DOT values local personal travel at 50% of hourly household income: about $14-19/h.
VALUE_OF_TIME_MEDIAN = 15.0
VALUE_OF_TIME_SIGMA = 0.5  # log-space spread: the middle 50% of clients lie in ~$10.7-21/h
# Gas at $3.30/gal, 23 mpg: $3.30 / 23 = $0.143 per mile = $0.089 per km.
ENERGY_COST_PER_KM = 0.09
MAX_WAIT_MIN = 1440.0  # the study counts clients who wait up to a day
# A client is matched only to a vehicle within 15 minutes' drive; farther ones wait in their
# zone's queue. Fagnant & Kockelman search in rings of growing distance up to a cap, within
# their 30-minute limit: a 15-minute drive leaves half of it for the queue.
MAX_PICKUP_MIN = 15.0

DESCRIPTION = (
    "Synthetic 21-zone Atlanta-like metro standing in for the study 'Deep Reinforcement Learning "
    "for Shared Autonomous Vehicles (SAV) Fleet Management', whose zone data is not public. One "
    "downtown core, 6 intown zones at 4.5 km and 14 suburbs at 10-12 km; road distance is 1.3 x "
    "straight line; hourly speeds slow in the 7-9 and 16-19 peaks and on core streets; demand is "
    "a gravity model scaled to 30,000 trips per weekday, with trip purposes and departure times "
    "from NHTS, jobs placed by Brookings' figures for Atlanta, commutes and trips from home that "
    "return in the evening, and flatter weekends at 75% of a weekday; 1,000 SAVs; parking scarce "
    "and dear downtown, cheap in the suburbs. Version 2; sources and assumptions in "
    "docs/scenarios/atlanta21.md."
)


def _zones() -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Zone names, ring index (0 core, 1 inner, 2 outer) and centroids in km."""
    names = CORE_NAMES + INNER_NAMES + OUTER_NAMES
    ring = np.array([0] * len(CORE_NAMES) + [1] * len(INNER_NAMES) + [2] * len(OUTER_NAMES))
    points = [(0.0, 0.0)]
    for k in range(len(INNER_NAMES)):
        bearing = 2 * math.pi * k / len(INNER_NAMES)  # clockwise from north
        points.append((INNER_RADIUS_KM * math.sin(bearing), INNER_RADIUS_KM * math.cos(bearing)))
    for k in range(len(OUTER_NAMES)):
        bearing = 2 * math.pi * k / len(OUTER_NAMES)
        radius = OUTER_RADII_KM[k % len(OUTER_RADII_KM)]
        points.append((radius * math.sin(bearing), radius * math.cos(bearing)))
    return names, ring, np.round(np.array(points), 3)


def _distance_km(centroids: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Road distance: straight line times the detour factor; the diagonal is the intra-zone trip."""
    straight = np.linalg.norm(centroids[:, None, :] - centroids[None, :, :], axis=-1)
    distance = DETOUR_FACTOR * straight
    intra = INTRA_ZONE_LENGTH_FACTOR * np.sqrt(np.array(ZONE_AREA_KM2)[ring])
    np.fill_diagonal(distance, intra)
    return distance


def _travel_time_min(distance: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(24, n, n) minutes: road km at the hour's speed, city-street km slower, plus access."""
    touches_core = (ring[:, None] == 0) | (ring[None, :] == 0)
    street_km = np.where(touches_core, np.minimum(distance, CORE_STREET_KM), 0.0)
    np.fill_diagonal(street_km, np.diag(distance))
    road_km = distance - street_km
    speed = np.array(ROAD_SPEED_KMH, dtype=float)[:, None, None]  # (24, 1, 1)
    hours = road_km / speed + street_km / (STREET_SPEED_FACTOR * speed)
    return 60.0 * hours + ACCESS_EGRESS_MIN


def _gravity(origin: np.ndarray, destination: np.ndarray, deterrence: np.ndarray) -> np.ndarray:
    """An origin-destination share matrix summing to 1."""
    flows = origin[:, None] * destination[None, :] * deterrence
    return flows / flows.sum()


def _hour_shares(pairs: tuple[tuple[int, float], ...]) -> np.ndarray:
    shares = np.zeros(HOURS_PER_DAY)
    for hour, share in pairs:
        shares[hour] = share
    return shares / shares.sum()


def _returns(outbound: np.ndarray) -> np.ndarray:
    """(24,) hour shares of the trips home that follow ``outbound`` after the dwell."""
    back = np.zeros(HOURS_PER_DAY)
    for hours, share in DWELL_HOURS:
        back += share * np.roll(outbound, hours)  # the latest returns wrap past midnight
    return back / back.sum()


def residents_and_jobs(ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) residents and jobs per zone, each as a share of the city's total."""
    residents = np.array(RESIDENTS_PER_KM2)[ring] * np.array(ZONE_AREA_KM2)[ring]
    intown = JOBS_WITHIN_3_MI_PCT
    per_ring = (
        intown * CORE_SHARE_OF_INTOWN_JOBS,
        intown * (1 - CORE_SHARE_OF_INTOWN_JOBS),
        JOBS_3_TO_10_MI_PCT,
    )
    jobs = np.array(per_ring)[ring] / np.bincount(ring)[ring]  # a ring's jobs, shared equally
    return residents / residents.sum(), jobs / jobs.sum()


def _demand_per_hour(distance: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(168, n, n) request rates by purpose: commutes, trips from home and back, the rest."""
    home, jobs = residents_and_jobs(ring)
    activity = 0.5 * (home + jobs)  # errands and leisure go where people work and live
    deterrence = np.exp(-distance / DETERRENCE_KM)
    np.fill_diagonal(deterrence, INTRA_ZONE_FACTOR * np.diag(deterrence))
    to_work = _gravity(home, jobs, deterrence)  # morning: from where people live to their jobs
    from_home = _gravity(home, activity, deterrence)  # errands and leisure from home...
    # ...and each matrix's transpose is the way back
    other = _gravity(activity, activity, deterrence)  # trips with neither end at home

    nhts = np.array(NHTS_PROFILE_PCT) / sum(NHTS_PROFILE_PCT)
    home_other = HOME_BASED_SHARE - COMMUTE_SHARE
    weekday = WEEKDAY_TRIPS * (
        0.5 * COMMUTE_SHARE * _hour_shares(TO_WORK_HOURS)[:, None, None] * to_work
        + 0.5 * COMMUTE_SHARE * _hour_shares(TO_HOME_HOURS)[:, None, None] * to_work.T
        + 0.5 * home_other * nhts[:, None, None] * from_home
        + 0.5 * home_other * _returns(nhts)[:, None, None] * from_home.T
        + (1 - HOME_BASED_SHARE) * nhts[:, None, None] * other
    )
    clock = np.arange(HOURS_PER_DAY) + 0.5  # mid-hour
    bell = np.exp(-0.5 * ((clock - WEEKEND_CENTRE_H) / WEEKEND_SPREAD_H) ** 2)
    weekend_shape = WEEKEND_FLOOR + (1 - WEEKEND_FLOOR) * bell
    weekend_shape /= weekend_shape.sum()
    weekend = (
        WEEKDAY_TRIPS
        * WEEKEND_TRIP_RATIO
        * (
            0.5 * HOME_BASED_SHARE * weekend_shape[:, None, None] * from_home
            + 0.5 * HOME_BASED_SHARE * _returns(weekend_shape)[:, None, None] * from_home.T
            + (1 - HOME_BASED_SHARE) * weekend_shape[:, None, None] * other
        )
    )
    return np.concatenate([weekday] * 5 + [weekend] * 2)


# Version 1's demand: home and work weights per zone by ring, 20% commutes and the other 80%
# symmetric within each hour.
V1_HOME_WEIGHT = (1.0, 3.0, 2.0)
V1_WORK_WEIGHT = (8.0, 3.0, 0.8)


def _demand_v1(distance: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(168, n, n) version 1's rates: weekday commutes + symmetric other trips."""
    home = np.array(V1_HOME_WEIGHT)[ring]
    work = np.array(V1_WORK_WEIGHT)[ring]
    deterrence = np.exp(-distance / DETERRENCE_KM)
    np.fill_diagonal(deterrence, INTRA_ZONE_FACTOR * np.diag(deterrence))
    to_work = _gravity(home, work, deterrence)
    other = _gravity(home + work, home + work, deterrence)
    nhts = np.array(NHTS_PROFILE_PCT) / sum(NHTS_PROFILE_PCT)
    weekday = WEEKDAY_TRIPS * (
        (1 - COMMUTE_SHARE) * nhts[:, None, None] * other
        + 0.5 * COMMUTE_SHARE * _hour_shares(TO_WORK_HOURS)[:, None, None] * to_work
        + 0.5
        * COMMUTE_SHARE
        * _hour_shares(TO_HOME_HOURS)[:, None, None]
        * _gravity(work, home, deterrence)
    )
    clock = np.arange(HOURS_PER_DAY) + 0.5
    bell = np.exp(-0.5 * ((clock - WEEKEND_CENTRE_H) / WEEKEND_SPREAD_H) ** 2)
    weekend_shape = WEEKEND_FLOOR + (1 - WEEKEND_FLOOR) * bell
    weekend_shape /= weekend_shape.sum()
    weekend = WEEKDAY_TRIPS * WEEKEND_TRIP_RATIO * weekend_shape[:, None, None] * other
    return np.concatenate([weekday] * 5 + [weekend] * 2)


def build_atlanta21(version: str = VERSION) -> Scenario:
    """Build the synthetic ``atlanta21`` scenario (deterministic; see docs/scenarios/atlanta21.md).

    ``version`` picks the calibration (`VERSIONS`); the default is the current one, which
    ``get_builtin("atlanta21")`` returns. The fleet starts parked in proportion to each zone's
    daily trip origins, capped at its parking spaces, so an episode does not open with the fleet
    stranded in the suburbs.
    """
    if version not in VERSIONS:
        raise ScenarioError("version", version, "one of " + ", ".join(VERSIONS))
    names, ring, centroids = _zones()
    distance = _distance_km(centroids, ring)
    spaces = np.array(PARKING_SPACES)[ring]
    demand = _demand_per_hour(distance, ring) if version == "2" else _demand_v1(distance, ring)
    return Scenario(
        name=NAME,
        zone_ids=tuple(range(len(names))),
        zone_names=names,
        centroids_km=centroids,
        travel_time_min=_travel_time_min(distance, ring),
        distance_km=distance,
        demand_per_hour=demand,
        parking_spaces=spaces,
        parking_fee_per_hour=np.array(PARKING_FEE_PER_HOUR)[ring],
        fleet_size=FLEET_SIZE,
        initial_vehicles=proportional_placement(FLEET_SIZE, demand.sum(axis=(0, 2)), spaces),
        value_of_time=ValueOfTime("lognormal", VALUE_OF_TIME_MEDIAN, VALUE_OF_TIME_SIGMA),
        energy_cost_per_km=ENERGY_COST_PER_KM,
        max_wait_min=MAX_WAIT_MIN,
        max_pickup_min=MAX_PICKUP_MIN,
        description=DESCRIPTION,
        version=version,
    )
