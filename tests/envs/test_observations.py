"""The "study", "extended" and "forecast" observations: values worked out on a hand-built
city, exact spaces in every env view."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

import savmarl.envs
from savmarl import ConfigError, fleet_v0
from savmarl.envs import EnvConfig
from savmarl.envs.planner import (
    CLOCK_FEATURES,
    EXTENDED_CHANNELS,
    FORECAST_STEPS,
    OBSERVATION_KINDS,
    extended_bounds,
    extended_observation,
    forecast_bounds,
    forecast_observation,
    observation_size,
)
from savmarl.sim import Simulator
from savmarl.vocabulary import OBSERVATIONS
from tests.cities import line_city, requests

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # upstream style advice


def tidal_line():
    """3 zones in a line, spaces (2, 1, 1), 2 vehicles parked in zone 0: the unit (fleet / n)
    is 2/3 of a vehicle. Hour 1 expects 1.5 requests from zone 0 and 0.5 from zone 2."""
    demand = np.zeros((168, 3, 3))
    demand[1, 0, 1] = 1.5
    demand[1, 2, 0] = 0.5
    city = line_city(spaces=(2, 1, 1), initial=(2, 0, 0), fees=(2.0, 1.0, 1.0))
    return dataclasses.replace(city, demand_per_hour=demand)


def blocks(observation: np.ndarray, n: int) -> dict[str, np.ndarray]:
    channels = observation[: 6 * n].reshape(6, n)
    return {**dict(zip(EXTENDED_CHANNELS, channels, strict=True)), "clock": observation[6 * n :]}


def test_extended_observation_at_the_start_counts_the_parked_fleet():
    sim = Simulator(tidal_line())
    sim.reset(seed=0)
    got = blocks(extended_observation(sim), 3)
    np.testing.assert_allclose(got["idle"], [3.0, 0, 0])  # 2 vehicles / (2/3)
    np.testing.assert_allclose(got["incoming"], 0)
    np.testing.assert_allclose(got["busy"], 0)
    np.testing.assert_allclose(got["queued"], 0)
    np.testing.assert_allclose(got["free_parking"], [0.0, 1.0, 1.0])  # zone 0's 2 spaces taken
    np.testing.assert_allclose(got["expected_requests"], 0)  # nothing expected at hour 0
    np.testing.assert_allclose(got["clock"], [0.0, 1.0, 0.0, 1.0, 0.0])  # Monday 00:00


def test_extended_observation_after_an_hour_of_hand_placed_trips():
    sim = Simulator(tidal_line())
    sim.reset(seed=0)
    # t=45: a client in zone 1 for zone 2; vehicle A leaves zone 0 (10 min), picks up at 55 and
    # drops off in zone 2 at 65. t=55: a second client in zone 1 for zone 2; vehicle B leaves
    # zone 0, picks up at 65. t=56: a client in zone 0 finds no free vehicle and queues.
    sim.step(np.arange(3), requests((45.0, 1, 2), (55.0, 1, 2), (56.0, 0, 1)))
    got = blocks(extended_observation(sim), 3)
    unit = 2 / 3
    np.testing.assert_allclose(got["idle"], 0)
    np.testing.assert_allclose(got["incoming"], [0, 0, 1 / unit])  # A frees up in zone 2 at 65
    np.testing.assert_allclose(got["busy"], [0, 1 / unit, 0])  # B drives to its pick-up in 1
    np.testing.assert_allclose(got["queued"], [1 / unit, 0, 0])
    np.testing.assert_allclose(got["free_parking"], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(got["expected_requests"], [1.5 / unit, 0, 0.5 / unit])
    day, week = 2 * np.pi / 24, 2 * np.pi / 168  # hour 1 of Monday
    clock = [np.sin(day), np.cos(day), np.sin(week), np.cos(week), 0.0]
    np.testing.assert_allclose(got["clock"], clock, rtol=1e-6)


def test_the_weekend_flag_and_the_hour_of_day():
    sim = Simulator(tidal_line(), start_hour=5 * 24 + 6)  # Saturday 06:00
    sim.reset(seed=0)
    clock = blocks(extended_observation(sim), 3)["clock"]
    np.testing.assert_allclose(clock[:2], [1.0, 0.0], atol=1e-6)  # a quarter of the day
    assert clock[4] == 1.0
    friday = Simulator(tidal_line(), start_hour=5 * 24 - 1)  # Friday 23:00
    friday.reset(seed=0)
    assert blocks(extended_observation(friday), 3)["clock"][4] == 0.0


def test_extended_bounds_are_the_fleet_the_unbounded_queue_and_the_busiest_hour():
    low, high = extended_bounds(tidal_line())
    n = 3
    assert low.shape == high.shape == (6 * n + len(CLOCK_FEATURES),)
    np.testing.assert_array_equal(high[: 3 * n], n)  # the whole fleet in one zone
    assert np.isinf(high[3 * n : 4 * n]).all()
    np.testing.assert_array_equal(high[4 * n : 5 * n], 1.0)
    np.testing.assert_allclose(high[5 * n : 6 * n], 1.5 / (2 / 3))  # zone 0 at hour 1
    np.testing.assert_array_equal(low[6 * n : 6 * n + 4], -1.0)


def forecast_blocks(observation: np.ndarray, n: int) -> dict[str, np.ndarray]:
    h = FORECAST_STEPS
    ahead = observation[6 * n : (6 + 2 * h + 1) * n]
    return {
        "extended": observation[: 6 * n],
        "free_by": ahead[: h * n].reshape(h, n),
        "requests": ahead[h * n : 2 * h * n].reshape(h, n),
        "relative_fare": ahead[2 * h * n :],
        "clock": observation[(6 + 2 * h + 1) * n :],
    }


def test_forecast_counts_each_vehicle_free_by_the_step_its_leg_ends():
    sim = Simulator(tidal_line(), step_minutes=10)
    sim.reset(seed=0)
    # t=1: a client in zone 0 for zone 2; a vehicle of zone 0 picks up at 3 (2 minutes inside
    # the zone) and drops off in zone 2 at 23: free by the end of the second coming step.
    sim.step(np.arange(3), requests((1.0, 0, 2)))
    got = forecast_blocks(forecast_observation(sim), 3)
    unit = 2 / 3
    np.testing.assert_allclose(got["extended"], extended_observation(sim)[: 6 * 3])
    np.testing.assert_allclose(got["free_by"][0], [1 / unit, 0, 0])  # the one parked
    for k in range(1, FORECAST_STEPS):
        np.testing.assert_allclose(got["free_by"][k], [1 / unit, 0, 1 / unit])
    # steps 1-5 ahead (minutes 10-60) lie in hour 0, which expects nothing; step 6 in hour 1
    np.testing.assert_allclose(got["requests"][:5], 0)
    np.testing.assert_allclose(got["requests"][5], [1.5 / 6 / unit, 0, 0.5 / 6 / unit])
    np.testing.assert_allclose(got["relative_fare"], 0)  # no fares
    np.testing.assert_allclose(got["clock"], extended_observation(sim)[6 * 3 :])


def test_forecast_relative_fare_is_the_zones_expected_fare_over_the_hours_mean():
    fares = np.zeros((24, 3, 3))
    fares[1, 0, 1] = 10.0  # 1.5 requests an hour from zone 0
    fares[1, 2, 0] = 30.0  # 0.5 from zone 2: the hour's mean fare is (15 + 15) / 2 = 15
    city = dataclasses.replace(tidal_line(), fare_per_trip=fares)
    sim = Simulator(city)
    sim.reset(seed=0)
    sim.step(np.arange(3), requests())
    got = forecast_blocks(forecast_observation(sim), 3)
    np.testing.assert_allclose(got["relative_fare"], [10 / 15, 0.0, 30 / 15], rtol=1e-6)
    low, high = forecast_bounds(city)
    assert high[(6 + 2 * FORECAST_STEPS) * 3] == pytest.approx(2.0)


def test_forecast_bounds_extend_the_extended_ones():
    city = tidal_line()
    n, h = 3, FORECAST_STEPS
    low, high = forecast_bounds(city)
    ext_low, ext_high = extended_bounds(city)
    assert low.shape == (observation_size(n, "forecast"),) == ((7 + 2 * h) * n + 5,)
    np.testing.assert_array_equal(high[: 6 * n], ext_high[: 6 * n])
    np.testing.assert_array_equal(high[-5:], ext_high[-5:])
    np.testing.assert_array_equal(low[-5:], ext_low[-5:])
    np.testing.assert_array_equal(high[6 * n : (6 + h) * n], n)  # the fleet, free by a step
    np.testing.assert_allclose(high[(6 + h) * n : (6 + 2 * h) * n], 1.5 / (2 / 3))


@pytest.mark.parametrize("observation", ["study", "extended", "forecast"])
def test_every_view_offers_the_observation_within_its_space(observation):
    n = 21  # atlanta21
    size = observation_size(n, observation)
    parallel = fleet_v0.parallel_env(observation=observation, mask_mode="info", episode_hours=30)
    planner = fleet_v0.parallel_env(
        observation=observation, mask_mode="dict", centralised=True, episode_hours=30
    )
    gym_env = gymnasium.make(savmarl.envs.PLANNER_ID, observation=observation, episode_hours=30)
    assert parallel.state_space.shape == (size,) == planner.state_space.shape
    assert parallel.observation_space("zone_0").shape == (size + n,)
    assert gym_env.observation_space.shape == (size,)
    observations, _ = parallel.reset(seed=3)
    planned, _ = planner.reset(seed=3)
    alone, _ = gym_env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        state = parallel.state()
        assert parallel.state_space.contains(state)
        np.testing.assert_array_equal(planned["planner"]["observation"], state)
        np.testing.assert_array_equal(alone, state)
        for agent in parallel.agents:
            row = observations[agent]
            assert parallel.observation_space(agent).contains(row)
            np.testing.assert_array_equal(row[:size], state)
        assert planner.observation_space("planner").contains(planned["planner"])
        actions = rng.integers(0, 4, n)
        observations, *_ = parallel.step({f"zone_{i}": int(a) for i, a in enumerate(actions)})
        planned, *_ = planner.step({"planner": actions})
        alone, *_ = gym_env.step(actions)


def test_every_observation_of_the_vocabulary_has_its_kind():
    assert tuple(OBSERVATION_KINDS) == OBSERVATIONS


def test_the_envs_default_stays_the_studys_observation():
    assert EnvConfig().observation == "study"
    env = fleet_v0.parallel_env(centralised=True)
    assert env.state_space.shape == (63,)
    assert env.state_space.low.min() == 0.0 and env.state_space.high.max() == 1.0


def test_an_unknown_observation_is_one_clear_error():
    with pytest.raises(ConfigError, match="observation.*'study', 'extended'"):
        EnvConfig(observation="pixels")


def test_the_cost_per_vehicle_reward_is_the_dollars_over_the_fleet():
    dollars = fleet_v0.parallel_env(centralised=True, reward="total_cost", episode_hours=3)
    scaled = fleet_v0.parallel_env(centralised=True, reward="cost_per_vehicle", episode_hours=3)
    dollars.reset(seed=1)
    scaled.reset(seed=1)
    fleet = dollars.core.scenario.fleet_size
    stay = np.zeros(21, np.int64)
    for _ in range(3):
        _, a, *_ = dollars.step({"planner": stay})
        _, b, *_, info = scaled.step({"planner": stay})
        assert b["planner"] == pytest.approx(a["planner"] / fleet)
        assert a["planner"] == pytest.approx(-info["planner"]["metric_total_cost"])
