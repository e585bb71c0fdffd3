"""The PettingZoo parallel env, its AEC form, the one-agent planner and the Gymnasium planner."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import savmarl.envs
from savmarl import ConfigError, fleet_v0
from savmarl.envs import EnvConfig, metrics_from_info
from savmarl.envs.planner import nearest_zones
from savmarl.scenario import get_builtin
from tests.cities import line_city

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # upstream style advice


@pytest.mark.parametrize("actions", ["nearest", "all"])
@pytest.mark.parametrize("mask_mode", ["dict", "info"])
@pytest.mark.parametrize("centralised", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_pettingzoo_api_conformance(actions, mask_mode, centralised, seed):
    options = dict(actions=actions, mask_mode=mask_mode, centralised=centralised)
    env = fleet_v0.parallel_env(**options)
    env.reset(seed=seed)
    parallel_api_test(env, num_cycles=30)  # the test caps episodes at num_cycles hours
    aec = parallel_to_aec(fleet_v0.parallel_env(**options))
    aec.reset(seed=seed)
    api_test(aec, num_cycles=30)


@pytest.mark.parametrize("decision", ["distribution", "rebalance"])
@pytest.mark.parametrize("centralised", [False, True])
def test_every_decision_passes_the_pettingzoo_checkers(decision, centralised):
    options = dict(decision=decision, centralised=centralised, mask_mode="info")
    env = fleet_v0.parallel_env(**options)
    env.reset(seed=0)
    parallel_api_test(env, num_cycles=12)
    aec = parallel_to_aec(fleet_v0.parallel_env(**options))
    aec.reset(seed=0)
    api_test(aec, num_cycles=12)


@pytest.mark.parametrize("decision", ["destination", "distribution", "rebalance"])
def test_every_decision_passes_the_gymnasium_checker(decision):
    env = gymnasium.make(savmarl.envs.PLANNER_ID, episode_hours=6, decision=decision)
    check_env(env.unwrapped)
    env.reset(seed=0)
    for _ in range(6):
        *_, truncated, info = env.step(env.action_space.sample())
    assert truncated and info["illegal_actions"] >= 0


def test_a_distribution_routes_freed_vehicles_and_leaves_parked_ones():
    env = fleet_v0.parallel_env(decision="distribution", centralised=True, mask_mode="info")
    observations, infos = env.reset(seed=4)
    n, width = 21, 4
    everywhere = np.ones((n, width), np.float32)  # un-normalised: each choice 1/4
    relocations = 0
    for _ in range(8):
        parked = env.core.sim.parked_per_zone()
        _, _, _, _, infos = env.step({"planner": everywhere})
        relocations += infos["planner"]["metric_relocations"]
        # weight on a masked choice counts as illegal; nothing else here is
        assert infos["planner"]["illegal_actions"] <= n
    assert relocations > 0  # freed vehicles drew other zones
    assert parked.sum() > 0


def test_rebalance_moves_idle_vehicles_towards_the_desired_shares():
    env = fleet_v0.parallel_env(decision="rebalance", centralised=True, mask_mode="info", k=21)
    env.reset(seed=0)
    sim = env.core.sim
    idle = sim.parked_per_zone()
    wanted = np.zeros(21, np.float32)
    wanted[0] = 1.0  # every idle vehicle to zone 0: the flow sends all it can
    _, _, _, _, infos = env.step({"planner": wanted})
    info = infos["planner"]
    assert info["illegal_actions"] == 0
    # every idle vehicle outside zone 0 leaves for it (those that find it full cruise on)
    assert info["metric_relocations"] == idle.sum() - idle[0] > 0


def test_the_rebalancing_flow_is_minimal_on_a_line():
    from savmarl.envs.decisions import RebalanceFlow, desired_counts

    # zones 0-1-2 on a line, 5 km apart: moving 2 vehicles from zone 0 to zone 2 may go
    # 0 -> 2 directly (10 km each) when allowed; nearest-2 tables only allow neighbours.
    distance = np.array([[1.0, 5.0, 10.0], [5.0, 1.0, 5.0], [10.0, 5.0, 1.0]])
    everywhere = np.tile(np.arange(3), (3, 1))
    moves = RebalanceFlow(everywhere, distance).solve(np.array([3, 0, 0]), np.array([1, 0, 2]))
    assert moves.tolist() == [[0, 0, 2], [0, 0, 0], [0, 0, 0]]
    # zone 1 short by 1, zones 0 and 2 have 1 spare each: the nearest spare goes (5 km, not 10)
    moves = RebalanceFlow(everywhere, distance).solve(np.array([2, 0, 1]), np.array([1, 1, 1]))
    assert moves.tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    counts, illegal = desired_counts(np.array([0.5, 0.5, np.nan]), np.array([3, 0, 1]))
    # zone 2's share is illegal and stands for its current 1/4: shares 0.5, 0.5, 0.25 of 4
    assert illegal == 1 and counts.sum() == 4 and counts.tolist() == [2, 1, 1]


def test_aec_factory_gives_the_same_agents():
    aec = fleet_v0.env(actions="all")
    aec.reset(seed=0)
    assert aec.possible_agents == [f"zone_{i}" for i in range(21)]


def test_gymnasium_planner_passes_check_env_and_is_registered():
    assert savmarl.envs.PLANNER_ID in gymnasium.registry
    env = gymnasium.make(savmarl.envs.PLANNER_ID, episode_hours=24)
    check_env(env.unwrapped)
    observation, info = env.reset(seed=0)
    assert observation.shape == (63,) and len(info["action_mask"]) == 21
    total = 0
    for _ in range(24):
        action = env.action_space.sample(mask=info["action_mask"])
        observation, reward, terminated, truncated, info = env.step(action)
        total += 1
        assert not terminated
    assert truncated and total == 24


def test_agents_spaces_and_observations():
    env = fleet_v0.parallel_env(actions="nearest", k=4, mask_mode="dict")
    observations, infos = env.reset(seed=3)
    n = 21
    assert env.agents == env.possible_agents == [f"zone_{i}" for i in range(n)]
    assert env.action_space("zone_0").n == 4
    assert env.observation_space("zone_5") is env.observation_space("zone_5")
    state = env.state()
    assert state.shape == (3 * n,) and env.state_space.contains(state)
    for i, agent in enumerate(env.agents):
        obs = observations[agent]
        assert env.observation_space(agent).contains(obs)
        assert obs["observation"].dtype == np.float32
        np.testing.assert_array_equal(obs["observation"][: 3 * n], state)
        identity = obs["observation"][3 * n :]
        assert identity[i] == 1 and identity.sum() == 1
    demand, fleet, free = state[:n], state[n : 2 * n], state[2 * n :]
    assert demand.sum() == pytest.approx(1, abs=1e-5)
    assert fleet.sum() == pytest.approx(1, abs=1e-5)  # every vehicle is in some zone
    scenario = get_builtin("atlanta21")
    expected_free = 1 - scenario.initial_vehicles / scenario.parking_spaces
    np.testing.assert_allclose(free, expected_free, atol=1e-6)


def test_nearest_actions_start_with_the_zone_itself():
    table = nearest_zones(get_builtin("atlanta21"), 4)
    assert np.array_equal(table[:, 0], np.arange(21))
    assert len({tuple(row) for row in table}) == 21 and all(len(set(r)) == 4 for r in table)


def test_shared_reward_info_and_truncation():
    env = fleet_v0.parallel_env(reward="paper", mask_mode="info")
    env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = {agent: 0 for agent in env.agents}
        _, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        metrics = metrics_from_info(infos["zone_0"])
        assert len(set(rewards.values())) == 1
        assert rewards["zone_3"] == pytest.approx(metrics.paper_reward)
        assert not any(terminations.values())
        assert all(type(flag) is bool for flag in truncations.values())
        assert all(truncations.values()) == (steps == 168)
        assert infos["zone_7"]["illegal_actions"] == 0
        assert infos["zone_7"]["action_mask"].dtype == np.int8
    assert steps == 168 and env.agents == []


def test_total_cost_reward():
    env = fleet_v0.parallel_env(reward="total_cost", episode_hours=10)
    env.reset(seed=0)
    for _ in range(10):
        _, rewards, _, _, infos = env.step({agent: 0 for agent in env.agents})
        assert rewards["zone_0"] == pytest.approx(-infos["zone_0"]["metric_total_cost"])


def test_episode_length_and_start_day_are_configurable():
    env = fleet_v0.parallel_env(episode_hours=5, start_hour=5 * 24)  # Saturday 00:00
    env.reset(seed=0)
    hours = []
    while env.agents:
        *_, infos = env.step({})
        hours.append(infos["zone_0"]["metric_hour_of_week"])
    assert hours == [120, 121, 122, 123, 124]


def test_a_zone_without_movable_vehicles_may_only_stay():
    # one vehicle, parked in zone 0; by default a parked vehicle stays, so neither zone has a
    # vehicle this hour's decision could move
    env = fleet_v0.parallel_env(scenario=line_city(), actions="all", mask_mode="dict")
    observations, _ = env.reset(seed=0)
    assert observations["zone_0"]["action_mask"].tolist() == [1, 0]
    assert observations["zone_1"]["action_mask"].tolist() == [0, 1]
    # in the study's reading the parked vehicle follows zone 0's decision: zone 0 may move
    env = fleet_v0.parallel_env(
        scenario=line_city(), actions="all", mask_mode="dict", move_parked=True
    )
    observations, _ = env.reset(seed=0)
    assert observations["zone_0"]["action_mask"].tolist() == [1, 1]
    assert observations["zone_1"]["action_mask"].tolist() == [0, 1]  # only "stay" (zone 1)
    # zone 1's illegal choice falls back to stay; zone 0 stays: nothing moves
    _, _, _, _, infos = env.step({"zone_0": 0, "zone_1": 0})
    assert infos["zone_0"]["illegal_actions"] == 1
    assert infos["zone_0"]["metric_relocations"] == 0


def test_missing_and_out_of_range_actions_fall_back_to_stay():
    env = fleet_v0.parallel_env(scenario=line_city(), actions="all", move_parked=True)
    env.reset(seed=0)
    *_, infos = env.step({"zone_0": 7})  # out of range; zone_1 missing
    assert infos["zone_0"]["illegal_actions"] == 2
    assert infos["zone_0"]["metric_relocations"] == 0
    *_, infos = env.step({"zone_0": np.int64(1)})  # a legal move: zone 0 -> zone 1
    assert infos["zone_0"]["metric_relocations"] == 1


def test_actions_for_unknown_agents_are_an_error():
    env = fleet_v0.parallel_env(episode_hours=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="zone_99"):
        env.step({"zone_99": 0})
    env.step({})
    env.step({})  # the last hour: agents leave
    with pytest.raises(ValueError, match="zone_0"):
        env.step({"zone_0": 0})


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("actions", "some"),
        ("k", 0),
        ("k", 22),
        ("reward", "profit"),
        ("mask_mode", "obs"),
        ("render_mode", "ascii"),
        ("episode_hours", 0),
        ("start_hour", 168),
        ("centralised", "yes"),
        ("scenario", "paris"),
        ("episode_days", 7),  # not an env option
        ("decision", "teleport"),
        ("move_parked", "yes"),
    ],
)
def test_bad_options_raise_one_clear_error(option, value):
    with pytest.raises(Exception) as error:
        fleet_v0.parallel_env(**{option: value})
    assert isinstance(error.value, (ConfigError, savmarl.ScenarioError))
    assert repr(value) in str(error.value) or str(value) in str(error.value)


def test_env_config_is_the_one_place_options_are_defined():
    """Every factory takes an EnvConfig, or its fields as keywords, with the same result."""
    config = EnvConfig(actions="all", reward="total_cost", episode_hours=5, start_hour=8)
    by_config = fleet_v0.parallel_env(config=config)
    by_keywords = fleet_v0.parallel_env(**config.as_dict())
    assert by_config.config == by_keywords.config == config
    assert fleet_v0.parallel_env(config=config, k=3).config == config.replace(k=3)
    planner = gymnasium.make("savmarl/FleetPlanner-v0", config=config).unwrapped
    assert planner.config == config.replace(mask_mode="info")
    assert EnvConfig().changed() == {} and config.changed()["reward"] == "total_cost"


def test_the_gymnasium_planner_refuses_a_dict_mask():
    with pytest.raises(ConfigError, match="mask_mode"):
        gymnasium.make("savmarl/FleetPlanner-v0", mask_mode="dict")


def _random_actions(env, observations, infos, rng):
    actions = {}
    for agent in env.agents:
        mask = infos[agent]["action_mask"]
        allowed = np.flatnonzero(mask)
        actions[agent] = int(rng.choice(allowed))
    return actions


def test_centralised_and_parallel_envs_give_the_same_trajectory():
    zones = fleet_v0.parallel_env(mask_mode="info", episode_hours=48)
    planner = fleet_v0.parallel_env(mask_mode="info", episode_hours=48, centralised=True)
    assert planner.possible_agents == ["planner"]
    assert planner.action_space("planner").nvec.tolist() == [4] * 21
    observations, infos = zones.reset(seed=11)
    planner_obs, planner_infos = planner.reset(seed=11)
    rng = np.random.default_rng(5)
    while zones.agents:
        np.testing.assert_array_equal(planner_obs["planner"], zones.state())
        np.testing.assert_array_equal(
            np.stack(planner_infos["planner"]["action_mask"]),
            np.stack([infos[a]["action_mask"] for a in zones.possible_agents]),
        )
        actions = _random_actions(zones, observations, infos, rng)
        joint = np.array([actions[a] for a in zones.possible_agents])
        observations, rewards, _, _, infos = zones.step(actions)
        planner_obs, planner_rewards, _, _, planner_infos = planner.step({"planner": joint})
        assert planner_rewards["planner"] == rewards["zone_0"]
        assert metrics_from_info(planner_infos["planner"]) == metrics_from_info(infos["zone_0"])
    assert planner.agents == []


def test_pickle_round_trip_continues_identically():
    env = fleet_v0.parallel_env(mask_mode="info", render_mode="rgb_array", episode_hours=30)
    observations, infos = env.reset(seed=2)
    for _ in range(10):
        observations, _, _, _, infos = env.step({agent: 1 for agent in env.agents})
    env.render()  # a live figure must not stop pickling
    copy = pickle.loads(pickle.dumps(env))
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    copy_obs, copy_infos = observations, infos
    while env.agents:
        step_a = env.step(_random_actions(env, observations, infos, rng_a))
        step_b = copy.step(_random_actions(copy, copy_obs, copy_infos, rng_b))
        observations, infos = step_a[0], step_a[4]
        copy_obs, copy_infos = step_b[0], step_b[4]
        assert step_a[1] == step_b[1]
        assert metrics_from_info(step_a[4]["zone_0"]) == metrics_from_info(step_b[4]["zone_0"])
        for agent in observations:
            np.testing.assert_array_equal(observations[agent], copy_obs[agent])


DETERMINISM_SCRIPT = """
import json, sys
import numpy as np
from savmarl import fleet_v0
env = fleet_v0.parallel_env(mask_mode="info", episode_hours=72)
observations, infos = env.reset(seed=int(sys.argv[1]))
rng = np.random.default_rng(0)
trace = []
while env.agents:
    actions = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
    observations, rewards, _, _, infos = env.step(actions)
    metrics = {k: v for k, v in infos["zone_0"].items() if k.startswith("metric_")}
    trace.append({"reward": rewards["zone_0"], "metrics": metrics,
                  "obs": observations["zone_4"].tolist(), "state": env.state().tolist()})
print(json.dumps(trace))
"""


def _trace(seed: int) -> list:
    result = subprocess.run(
        [sys.executable, "-c", DETERMINISM_SCRIPT, str(seed)],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    return json.loads(result.stdout)


def test_many_steps_repeat_exactly_in_new_processes():
    first, second = _trace(seed=4), _trace(seed=4)
    assert len(first) == 72
    assert first == second
    other = _trace(seed=5)
    requests = [[h["metrics"]["metric_requests"] for h in trace] for trace in (first, other)]
    assert requests[0] != requests[1]


def test_supersuit_vector_env_runs_a_full_episode():
    import supersuit

    env = fleet_v0.parallel_env(mask_mode="info")
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    vec = supersuit.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    observations, infos = vec.reset(seed=0)
    assert observations.shape == (42, 84)  # 2 copies x 21 zones, 4n features each
    for step in range(1, 169):
        observations, rewards, terminations, truncations, infos = vec.step(np.zeros(42, int))
        assert rewards.shape == (42,) and not terminations.any()
        assert truncations.all() == (step == 168)
    assert "terminal_observation" in infos[0]  # SB3 convention: reset within the last step


def test_rgb_rendering_and_gif(tmp_path):
    from PIL import Image

    from savmarl.envs.render import save_gif

    env = fleet_v0.parallel_env(render_mode="rgb_array", episode_hours=3)
    env.reset(seed=0)
    frames = [env.render()]
    while env.agents:
        env.step({agent: 1 for agent in env.agents})
        frames.append(env.render())
    assert frames[0].shape == (640, 640, 3) and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[-1])  # the picture follows the state
    path = save_gif(frames, tmp_path / "episode.gif")
    with Image.open(path) as gif:
        assert gif.n_frames == len(frames)
    env.close()
    assert fleet_v0.parallel_env().render() is None  # no render mode, no picture
