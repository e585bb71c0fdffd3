"""Steps of any length, episodes of any length, zone matching, one-step patience, profit and
the protocol presets, at the env layer."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

from savmarl import ConfigError, Scenario, fleet_v0
from savmarl.envs import PLANNER_ID, metrics_from_info
from savmarl.envs.core import LISTED_WHERE_SET, STEP_MINUTES, EnvConfig
from savmarl.envs.planner import stay_actions
from savmarl.envs.protocols import PROTOCOLS, apply_protocol
from savmarl.envs.render import clock_label
from savmarl.envs.rollout import run_policy
from savmarl.sim import sample_hours
from savmarl.sim.metrics import hour_reward
from savmarl.sim.state import CRUISING, IN_SERVICE, LEG_END, RELOCATING
from savmarl.vocabulary import PROTOCOL_NAMES
from tests.cities import line_city

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # upstream style advice

STORED = Path(__file__).resolve().parents[1] / "fixtures" / "v0.1.0"


# ------------------------------------------------------------------- the options themselves
def test_the_step_lengths_are_the_divisors_of_an_hour():
    assert STEP_MINUTES == (1, 2, 3, 4, 5, 6, 10, 12, 15, 20, 30, 60)
    for minutes in STEP_MINUTES:
        config = EnvConfig(step_minutes=minutes)
        assert config.steps_per_hour * minutes == 60
        assert config.steps_per_episode == 168 * 60 // minutes


@pytest.mark.parametrize("minutes", [7, 0, -5, 90, 120, 5.0, "5", True, None])
def test_a_step_that_does_not_divide_an_hour_is_refused(minutes):
    with pytest.raises(ConfigError, match="step_minutes.*divides 60") as refused:
        EnvConfig(step_minutes=minutes)
    assert repr(minutes) in str(refused.value)


def test_a_week_of_five_minute_steps_is_2016_steps():
    assert EnvConfig(step_minutes=5).steps_per_episode == 2016
    assert EnvConfig(step_minutes=5, episode_hours=2).steps_per_episode == 24


def test_episode_steps_sets_the_length_and_episode_hours_may_not_disagree():
    assert EnvConfig(episode_steps=20, step_minutes=3).steps_per_episode == 20
    assert EnvConfig(episode_steps=20).steps_per_episode == 20  # 20 hourly steps
    # the same length said twice is fine; another one is one clear error
    assert EnvConfig(episode_steps=20, step_minutes=3, episode_hours=1).steps_per_episode == 20
    with pytest.raises(ConfigError, match="episode_hours: got 3.*episode_steps=20"):
        EnvConfig(episode_steps=20, step_minutes=3, episode_hours=3)
    for bad in (0, -1, 2.5, "20", True):
        with pytest.raises(ConfigError, match="episode_steps"):
            EnvConfig(episode_steps=bad)


@pytest.mark.parametrize(
    ("option", "value"), [("matching", "lp"), ("patience", "forever"), ("matching", None)]
)
def test_matching_and_patience_take_their_names_only(option, value):
    with pytest.raises(ConfigError, match=option):
        EnvConfig(**{option: value})


def test_the_new_options_are_learnt_but_the_episode_length_is_not():
    learnt = EnvConfig().learnt()
    assert {"step_minutes", "matching", "patience"} <= set(learnt)
    assert "episode_steps" not in learnt and "episode_hours" not in learnt
    changed = EnvConfig(step_minutes=5, matching="zone", patience="step", episode_steps=9)
    assert changed.changed() == {
        "step_minutes": 5, "matching": "zone", "patience": "step", "episode_steps": 9,
    }  # fmt: skip


# ------------------------------------------------- what a default config records is unchanged
def _stored_env(run: str) -> dict:
    return json.loads((STORED / run / "config.json").read_text())["env"]


@pytest.mark.parametrize("run", ["complete", "interrupted"])
def test_a_config_of_a_released_run_gives_the_dict_it_gave_then(run):
    """Run ids and spec files hash `EnvConfig.as_dict`: the options added since leave the
    dict of a config of the released options as it was, byte for byte."""
    stored = _stored_env(run)
    config = EnvConfig.build(**stored)
    assert json.dumps(config.as_dict(), sort_keys=True) == json.dumps(stored, sort_keys=True)
    assert sorted(EnvConfig().as_dict()) == sorted(stored)
    assert set(LISTED_WHERE_SET).isdisjoint(stored)
    # set, each of them is there, so a run that sets one gets a run id of its own
    for name, value in {"step_minutes": 5, "matching": "zone", "patience": "step",
                        "episode_steps": 20}.items():  # fmt: skip
        assert config.replace(**{name: value}).as_dict()[name] == value


def test_a_default_run_keeps_its_run_id():
    """A default run's id hashes the same configuration as before the options came: its
    resolved env is the released dict, and its readable fields name none of them."""
    from savmarl.experiments.runs import RunSpec

    stored = _stored_env("complete")
    default = RunSpec("train", "dqn", seed=1, weeks=2)
    assert default.resolved()["env"] == {**stored, **EnvConfig().as_dict()}
    assert default.resolved()["env"].keys() == stored.keys()
    assert set(LISTED_WHERE_SET).isdisjoint(default.as_dict())
    stepped = RunSpec("train", "dqn", seed=1, weeks=2, env=EnvConfig(step_minutes=5))
    assert stepped.run_id != default.run_id and stepped.as_dict()["step_minutes"] == 5
    for name, value in {"matching": "zone", "patience": "step"}.items():
        other = RunSpec("train", "dqn", seed=1, weeks=2, env=EnvConfig(**{name: value}))
        assert other.run_id not in (default.run_id, stepped.run_id)


RELEASED_RUN_IDS = {
    ("train", "dqn", "atlanta21"): "dqn-centralised-nearest4-seed1-faecb409cc",
    ("baseline", "stay", "atlanta21"): "stay-nearest4-seed0-ee3e64b988",
    ("train", "dqn", "manhattan61"): "dqn-centralised-nearest4-seed1-a1293ce532",
}
"""Run ids of default runs, as savmarl gave them before steps, episode steps, matching and
patience were options (the scenarios' content is part of the id, and stays as it was)."""


@pytest.mark.parametrize(("kind", "method", "scenario"), sorted(RELEASED_RUN_IDS))
def test_default_run_ids_are_the_ones_given_before(kind, method, scenario):
    from savmarl.experiments.runs import RunSpec

    seeds = {"seed": 1, "weeks": 2} if kind == "train" else {}
    spec = RunSpec(kind, method, scenario=scenario, **seeds)
    assert spec.run_id == RELEASED_RUN_IDS[kind, method, scenario]


def test_the_defaults_hold_every_option():
    defaults = EnvConfig.defaults()
    assert sorted(defaults) == sorted(EnvConfig.fields())
    assert EnvConfig(**defaults) == EnvConfig()
    assert defaults["step_minutes"] == 60 and defaults["episode_steps"] is None


# ------------------------------------------------------------------ the envs at any step
def fare_city(reference_step_minutes: int = 3, start_hour: int = 0) -> Scenario:
    """A five-zone line city with a flat $10 fare, a vehicle-time cost and a busy week."""
    city = line_city(spaces=(4,) * 5, initial=(2, 1, 1, 1, 1), fees=(1.0,) * 5, max_wait=20.0)
    n = city.n_zones
    demand = np.full((168, n, n), 1.5)
    return dataclasses.replace(
        city,
        demand_per_hour=demand,
        fare_per_trip=np.full((24, n, n), 10.0),
        vehicle_cost_per_min=0.05,
        start_hour=start_hour,
        reference_step_minutes=reference_step_minutes,
    )


def _stay(env) -> dict:
    """The planner's joint action by which every zone stays."""
    return {"planner": stay_actions(env.core.table)}


def _play(env, seed: int = 0) -> list[dict]:
    """Every step's info of one episode of the planner under `_stay`."""
    env.reset(seed=seed)
    infos = []
    while env.agents:
        *_, truncations, step_infos = env.step(_stay(env))
        infos.append({**step_infos["planner"], "truncated": truncations["planner"]})
    return infos


def test_a_week_of_five_minute_steps_meets_the_hourly_weeks_clients():
    """The demand does not depend on the step: the same seed gives the same clients, so a
    week at 5 minutes has exactly the hourly week's requests, and, under fixed decisions, about
    its service and costs (only the step boundaries differ)."""
    hourly = _play(fleet_v0.parallel_env(centralised=True, mask_mode="info"))
    fine = _play(fleet_v0.parallel_env(centralised=True, mask_mode="info", step_minutes=5))
    assert len(hourly) == 168 and len(fine) == 2016
    assert [i["truncated"] for i in fine].count(True) == 1 and fine[-1]["truncated"]

    def total(infos, name):
        return sum(info["metric_" + name] for info in infos)

    assert total(fine, "requests") == total(hourly, "requests") > 0
    by_hour = np.add.reduceat([i["metric_requests"] for i in fine], np.arange(0, 2016, 12))
    np.testing.assert_array_equal(by_hour, [i["metric_requests"] for i in hourly])
    for name in ("served", "total_cost", "empty_km", "wait_cost"):
        assert total(fine, name) == pytest.approx(total(hourly, name), rel=0.05), name
    assert fine[-1]["elapsed_steps"] == 2016 and fine[-1]["elapsed_hours"] == 168


def test_twenty_three_minute_steps_from_the_scenario_s_start_hour():
    """A 20-step episode of 3-minute steps from 19:00 (the scenario's own start) ends by
    truncation after 20 steps, at 20:00, and tells its clock in hours and minutes."""
    env = fleet_v0.parallel_env(
        fare_city(start_hour=19), centralised=True, mask_mode="info", step_minutes=3,
        episode_steps=20,
    )  # fmt: skip
    _, infos = env.reset(seed=0)
    assert (infos["planner"]["hour_of_week"], infos["planner"]["minute_of_hour"]) == (19, 0)
    steps = _play(env)
    assert len(steps) == 20 and [s["truncated"] for s in steps] == [False] * 19 + [True]
    assert [s["elapsed_steps"] for s in steps] == list(range(1, 21))
    assert [s["minute_of_hour"] for s in steps[:3]] == [3, 6, 9]
    assert (steps[-1]["hour_of_week"], steps[-1]["minute_of_hour"]) == (20, 0)
    assert env.core.sim.step_minutes == 3 and env.max_cycles == 20
    # start_hour counts from the scenario's start: 2 hours after it is 21:00
    later = fleet_v0.parallel_env(fare_city(start_hour=19), start_hour=2, episode_steps=1)
    _, infos = later.reset(seed=0)
    assert infos["zone_0"]["hour_of_week"] == 21


def test_max_cycles_counts_steps():
    env = fleet_v0.parallel_env(step_minutes=15, max_cycles=6)
    assert env.max_cycles == env.config.steps_per_episode == 6
    assert env.config.episode_steps == 6
    assert fleet_v0.parallel_env(max_cycles=6).config.episode_hours == 6  # hourly, as before
    with pytest.raises(ConfigError, match="max_cycles"):
        fleet_v0.parallel_env(step_minutes=15, episode_steps=4, max_cycles=6)


def test_the_observation_is_the_coming_step_s():
    """Expected requests are the hour's rate times the step's share of the hour; the clock
    reads the step's minutes as fractions of an hour; incoming counts what frees up within
    the step."""
    city = fare_city()
    env = fleet_v0.parallel_env(
        city, centralised=True, observation="extended", step_minutes=15, mask_mode="info"
    )
    observation, _ = env.reset(seed=0)
    n = city.n_zones
    unit = city.fleet_size / n
    expected = observation["planner"][5 * n : 6 * n]
    np.testing.assert_allclose(expected, city.demand_per_hour[0].sum(axis=1) * 0.25 / unit)
    assert env.state_space.contains(observation["planner"])
    hourly = fleet_v0.parallel_env(city, centralised=True, observation="extended")
    np.testing.assert_allclose(
        hourly.state_space.high[5 * n : 6 * n], 4 * env.state_space.high[5 * n : 6 * n]
    )
    for _ in range(3):  # to 00:45
        observation, *_ = env.step(_stay(env))
    clock = observation["planner"][6 * n :]
    hours = 0.75
    day, week = 2 * np.pi * hours / 24, 2 * np.pi * hours / 168
    np.testing.assert_allclose(
        clock, [np.sin(day), np.cos(day), np.sin(week), np.cos(week), 0.0], atol=1e-6
    )
    sim = env.core.sim
    leg_end = sim.state.vehicle_float[:, LEG_END]
    due = (sim.state.vehicle_state == IN_SERVICE) & (leg_end < sim.time_min + 15)
    moving = np.isin(sim.state.vehicle_state, (CRUISING, RELOCATING))
    incoming = np.bincount(sim.state.vehicle_zone[due | moving], minlength=n) / unit
    np.testing.assert_allclose(observation["planner"][n : 2 * n], incoming, rtol=1e-6)


def test_the_profit_reward_is_the_step_s_profit():
    env = fleet_v0.parallel_env(
        fare_city(), centralised=True, reward="profit", step_minutes=10, episode_hours=6,
        mask_mode="info",
    )  # fmt: skip
    env.reset(seed=0)
    rewards, profits = [], []
    while env.agents:
        _, reward, *_, infos = env.step(_stay(env))
        rewards.append(reward["planner"])
        profits.append(hour_reward(metrics_from_info(infos["planner"]), "profit"))
    assert len(rewards) == 36
    assert rewards == pytest.approx(profits) and any(r != 0 for r in rewards)
    assert sum(rewards) > 0  # $10 a trip, a few cents a minute: serving pays


@pytest.mark.parametrize("scenario", ["atlanta21", "line"])
def test_profit_is_refused_without_fares(scenario):
    city = line_city() if scenario == "line" else scenario
    for make in (
        lambda: fleet_v0.parallel_env(city, reward="profit"),
        lambda: gymnasium.make(PLANNER_ID, scenario=city, reward="profit"),
    ):
        with pytest.raises(ConfigError, match="reward: got 'profit'.*has no fares"):
            make()


def test_matching_and_patience_reach_the_simulator():
    env = fleet_v0.parallel_env(fare_city(), matching="zone", patience="step", step_minutes=4)
    sim = env.core.sim
    assert (sim.matching, sim.patience, sim.step_minutes) == ("zone", "step", 4)
    default = fleet_v0.parallel_env(fare_city()).core.sim
    assert (default.matching, default.patience, default.step_minutes) == (
        "radius", "scenario", 60,
    )  # fmt: skip


def test_one_step_patience_leaves_no_client_queued_past_their_step():
    """Under one-step patience a client still unassigned when their step ends is lost: no
    step ends with a queue, and the lost are counted; the scenario's patience lets clients
    queue on. The vehicles start in zone 0 only, so zone matching loses the other zones'."""
    city = dataclasses.replace(fare_city(), initial_vehicles=(4, 0, 0, 0, 0), fleet_size=4)
    options = dict(centralised=True, mask_mode="info", step_minutes=5, episode_steps=24)
    zoned = _play(fleet_v0.parallel_env(city, matching="zone", patience="step", **options))
    radius = _play(fleet_v0.parallel_env(city, **options))
    requests = sum(s["metric_requests"] for s in zoned)
    assert requests == sum(s["metric_requests"] for s in radius) > 0
    assert all(s["zone_queued"].sum() == 0 for s in zoned)
    assert any(s["zone_queued"].sum() > 0 for s in radius)
    lost = sum(s["metric_abandoned"] for s in zoned)
    served = sum(s["metric_served"] for s in zoned)
    assert lost > 0 and served + lost + zoned[-1]["zone_waiting"].sum() == requests


# ------------------------------------------------------------------------ the protocols
def test_the_rl4amod_protocol_sets_its_options():
    city = fare_city(reference_step_minutes=4, start_hour=19)
    config = apply_protocol("rl4amod", city)
    assert config.changed() == {
        "step_minutes": 4, "episode_steps": 20, "matching": "zone", "patience": "step",
        "reward": "profit",
    }  # fmt: skip
    assert config.first_hour(city) == 19 and config.steps_per_episode == 20
    assert tuple(PROTOCOLS) == PROTOCOL_NAMES == ("rl4amod",)  # choices that load no env
    env = fleet_v0.parallel_env(city, centralised=True, protocol="rl4amod", mask_mode="info")
    assert env.config == config.replace(mask_mode="info")
    steps = _play(env)
    assert len(steps) == 20 and steps[-1]["truncated"]
    assert (steps[-1]["hour_of_week"], steps[-1]["minute_of_hour"]) == (20, 20)
    planner = gymnasium.make(PLANNER_ID, scenario=city, protocol="rl4amod").unwrapped
    assert planner.config == config.replace(mask_mode="info")


def test_a_protocol_combines_with_the_options_it_leaves_alone_and_refuses_others():
    city = fare_city()
    config = apply_protocol("rl4amod", city, EnvConfig(actions="all"), {"decision": "rebalance"})
    assert (config.actions, config.decision, config.reward) == ("all", "rebalance", "profit")
    # the preset's own value given again is no conflict
    assert apply_protocol("rl4amod", city, explicit={"matching": "zone"}) == config.replace(
        actions="nearest", decision="destination"
    )
    with pytest.raises(ConfigError, match="step_minutes: got 5.*protocol 'rl4amod'"):
        fleet_v0.parallel_env(city, protocol="rl4amod", step_minutes=5)
    with pytest.raises(ConfigError, match="reward: got 'total_cost'.*protocol 'rl4amod'"):
        apply_protocol("rl4amod", city, EnvConfig(reward="total_cost"))
    with pytest.raises(ConfigError, match="episode_hours"):
        fleet_v0.parallel_env(city, protocol="rl4amod", episode_hours=2)
    with pytest.raises(ConfigError, match="protocol: got 'sumo'"):
        fleet_v0.parallel_env(city, protocol="sumo")
    with pytest.raises(ConfigError, match="reward: got 'profit'.*has no fares"):
        fleet_v0.parallel_env("atlanta21", protocol="rl4amod")


def test_no_protocol_changes_nothing():
    city = fare_city()
    config = EnvConfig(actions="all", step_minutes=5)
    assert apply_protocol(None, city, config) == config
    assert apply_protocol(None, city, None, {"k": 3}) == EnvConfig(k=3)
    assert fleet_v0.parallel_env(city, protocol=None).config == EnvConfig()


# ------------------------------------------------------------------- library conventions
@pytest.mark.parametrize("centralised", [False, True])
def test_the_pettingzoo_checkers_pass_at_three_minute_steps(centralised):
    options = dict(step_minutes=3, centralised=centralised, mask_mode="info")
    env = fleet_v0.parallel_env(fare_city(), reward="profit", **options)
    env.reset(seed=0)
    parallel_api_test(env, num_cycles=25)
    aec = parallel_to_aec(fleet_v0.parallel_env(fare_city(), **options))
    aec.reset(seed=0)
    api_test(aec, num_cycles=25)


@pytest.mark.parametrize("observation", ["study", "extended"])
def test_the_gymnasium_checker_passes_at_three_minute_steps(observation):
    env = gymnasium.make(
        PLANNER_ID, scenario=fare_city(), step_minutes=3, episode_steps=20, reward="profit",
        observation=observation, decision="rebalance",
    )  # fmt: skip
    check_env(env.unwrapped)
    env.reset(seed=0)
    for step in range(20):
        observation_, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(observation_)
        assert not terminated and truncated == (step == 19)
    assert info["elapsed_steps"] == 20


# ------------------------------------------------------------------------------ rendering
def test_the_frame_is_labelled_with_the_step_s_clock_time():
    env = fleet_v0.parallel_env(fare_city(start_hour=19), step_minutes=15, render_mode="rgb_array")
    env.reset(seed=0)
    assert clock_label(env.core.sim) == "Mon 19:00"
    for _ in range(3):
        env.step({})
    assert clock_label(env.core.sim) == "Mon 19:45"
    frame = env.render()
    assert "19:45" in env.core._renderer.axes.get_title()
    assert frame.shape == (640, 640, 3)
    env.close()


class _Stay:
    """A planner policy that keeps every vehicle where it is (-1: each zone stays)."""

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation, action_mask, info):
        return np.full(len(action_mask), -1)


def test_run_policy_plays_a_protocol_s_own_episode_or_whole_weeks():
    city = fare_city(start_hour=19)
    config = apply_protocol("rl4amod", city)
    result = run_policy(city, _Stay(), weeks=None, config=config)
    assert len(result.hours) == 20 and len(result.weekly_rewards) == 1
    assert result.weekly_rewards[0] == pytest.approx(sum(h.paper_reward for h in result.hours))
    week = run_policy(city, _Stay(), weeks=1, step_minutes=30)
    assert len(week.hours) == 336 and len(week.weekly_rewards) == 1
    with pytest.raises(ConfigError, match="episode_steps: got 20.*168 hours"):
        run_policy(city, _Stay(), weeks=1, config=config)  # 20 steps are not a week


# -------------------------------------------------------------------------------- what-if
def test_what_if_with_perfect_information_foresees_the_coming_steps():
    """Under no moves and freed vehicles staying, the what-if cost of the coming 4 steps of 15
    minutes is what the env then meets under the stay decision."""
    env = fleet_v0.parallel_env(fare_city(), centralised=True, mask_mode="info", step_minutes=15)
    env.reset(seed=3)
    env.step(_stay(env))
    n = env.core.n_zones
    foreseen = env.core.what_if([np.zeros((n, n), np.int64)], 4)
    costs = []
    for _ in range(4):
        *_, infos = env.step(_stay(env))
        costs.append(infos["planner"]["metric_total_cost"])
    assert foreseen == [pytest.approx(sum(costs))] and sum(costs) > 0


def test_drawn_what_if_clients_are_the_hours_drawn_whole_then_cut_into_steps():
    env = fleet_v0.parallel_env(fare_city(), centralised=True, mask_mode="info", step_minutes=15)
    env.reset(seed=0)
    env.step(_stay(env))  # the coming step is 00:15-00:30
    city = env.core.scenario
    steps = env.core.drawn_requests(np.random.default_rng(7), 6)  # 00:15 to 01:45
    hours = sample_hours(np.random.default_rng(7), city.demand_per_hour[:2], 0.0,
                         city.value_of_time)  # fmt: skip
    assert len(steps) == 6
    for i, step in enumerate(steps):
        assert ((step.time >= 15 + 15 * i) & (step.time < 30 + 15 * i)).all()
    every = np.concatenate([hour.time for hour in hours])
    expected = every[(every >= 15) & (every < 105)]
    np.testing.assert_array_equal(np.concatenate([s.time for s in steps]), expected)
    assert len(expected) > 0
    # at hourly steps, the coming hours themselves
    hourly = fleet_v0.parallel_env(fare_city(), centralised=True, mask_mode="info")
    hourly.reset(seed=0)
    drawn = hourly.core.drawn_requests(np.random.default_rng(7), 2)
    for got, hour in zip(drawn, hours, strict=True):
        np.testing.assert_array_equal(got.time, hour.time)
