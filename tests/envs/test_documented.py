"""What docs/envs.md tells a new user, checked against the envs: the stay index, state() after
the last step, reset() without a seed, the masks each view hands out, the metric keys, the two
hour keys, the rewards' scales and the EnvConfig snippet."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from savmarl import fleet_v0
from savmarl.envs import METRIC_NAMES
from savmarl.envs.planner import stay_actions
from savmarl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "envs.md"
TINY3 = load_scenario(ROOT / "examples" / "tiny3")
HOURS = 6


def _play(env, actions, steps: int) -> list[dict]:
    """The first zone's infos over ``steps`` steps of ``actions`` (a dict of fixed actions)."""
    infos = []
    for _ in range(steps):
        infos.append(env.step({a: actions[a] for a in env.agents})[4]["zone_0"])
    return infos


def test_stay_is_index_0_under_nearest_and_z_under_all():
    nearest = fleet_v0.parallel_env(scenario=TINY3, k=2, episode_hours=HOURS)
    everywhere = fleet_v0.parallel_env(scenario=TINY3, actions="all", episode_hours=HOURS)
    elsewhere = fleet_v0.parallel_env(scenario=TINY3, actions="all", episode_hours=HOURS)
    for env in (nearest, everywhere, elsewhere):
        env.reset(seed=1)
    zones = range(len(nearest.possible_agents))
    stay_nearest = {f"zone_{z}": 0 for z in zones}
    stay_all = {f"zone_{z}": z for z in zones}
    # (z + 1) mod n: every zone names another zone
    move_all = {f"zone_{z}": (z + 1) % len(zones) for z in zones}
    moved = [sum(info["metric_relocations"] for info in _play(env, plan, HOURS))
             for env, plan in ((nearest, stay_nearest), (everywhere, stay_all),
                               (elsewhere, move_all))]  # fmt: skip
    assert moved[0] == moved[1] == 0 < moved[2]
    assert list(stay_actions(everywhere.core.table)) == list(zones)


def test_state_works_after_the_last_step_and_is_the_state_the_episode_ended_in():
    short = fleet_v0.parallel_env(scenario=TINY3, k=2, episode_hours=HOURS)
    longer = fleet_v0.parallel_env(scenario=TINY3, k=2, episode_hours=HOURS + 1)
    for env in (short, longer):
        env.reset(seed=4)
    stay = dict.fromkeys(short.possible_agents, 0)
    _play(short, stay, HOURS)
    _play(longer, stay, HOURS)
    assert short.agents == [] and longer.agents  # one ended, the other goes on
    np.testing.assert_array_equal(short.state(), longer.state())
    with pytest.raises(RuntimeError, match="episode is over"):
        short.step({})


def test_reset_without_a_seed_carries_on_the_same_generator():
    first, second = (fleet_v0.parallel_env(scenario=TINY3, k=2, episode_hours=HOURS)
                     for _ in range(2))  # fmt: skip
    stay = dict.fromkeys(first.possible_agents, 0)
    weeks = []
    for env in (first, second):
        env.reset(seed=7)
        one = [i["metric_requests"] for i in _play(env, stay, HOURS)]
        env.reset()
        two = [i["metric_requests"] for i in _play(env, stay, HOURS)]
        weeks.append((one, two))
    assert weeks[0] == weeks[1]  # alike after one seed
    assert weeks[0][0] != weeks[0][1]  # new clients, not the seeded episode again


def test_zone_agents_get_the_mask_alone_and_the_planner_also_its_array():
    zones = fleet_v0.parallel_env(scenario=TINY3, k=2, mask_mode="info")
    planner = fleet_v0.parallel_env(scenario=TINY3, k=2, mask_mode="info", centralised=True)
    _, zone_infos = zones.reset(seed=0)
    _, planner_infos = planner.reset(seed=0)
    assert "action_mask" in zone_infos["zone_0"]
    assert "action_mask_array" not in zone_infos["zone_0"]
    assert planner_infos["planner"]["action_mask_array"].shape == (3, 2)
    assert len(planner_infos["planner"]["action_mask"]) == 3


def test_the_documented_metric_keys_are_every_metric():
    row = next(line for line in DOC.read_text().splitlines() if "`metric_<name>`" in line)
    documented = re.findall(r"`metric_(\w+)`", row)
    assert documented == [f"{name}" for name in METRIC_NAMES]


def test_hour_of_week_is_the_coming_hour_and_metric_hour_of_week_the_past_one():
    env = fleet_v0.parallel_env(scenario=TINY3, k=2, start_hour=166, episode_hours=4)
    _, infos = env.reset(seed=0)
    assert infos["zone_0"]["hour_of_week"] == 166
    for info in _play(env, dict.fromkeys(env.possible_agents, 0), 4):
        assert info["metric_hour_of_week"] == (info["hour_of_week"] - 1) % 168


def test_the_rewards_are_the_hours_dollars_and_those_per_vehicle():
    rewards = {}
    for reward in ("total_cost", "cost_per_vehicle", "paper"):
        env = fleet_v0.parallel_env(scenario=TINY3, k=2, episode_hours=HOURS, reward=reward)
        env.reset(seed=2)
        got = []
        for _ in range(HOURS):
            _, step_rewards, _, _, infos = env.step(dict.fromkeys(env.agents, 0))
            assert len(set(step_rewards.values())) == 1  # every zone gets the same reward
            got.append((step_rewards["zone_0"], infos["zone_0"]))
        rewards[reward] = got
    fleet = TINY3.fleet_size
    for (dollars, info), (per_vehicle, _), (paper, _) in zip(*rewards.values(), strict=True):
        assert dollars == pytest.approx(-info["metric_total_cost"])
        assert per_vehicle == pytest.approx(dollars / fleet)
        assert paper == pytest.approx(info["metric_paper_reward"])


def test_the_envconfig_snippet_runs_on_its_own():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    snippet = next(block for block in blocks if "EnvConfig(" in block)
    namespace: dict = {}
    exec(compile(snippet, str(DOC), "exec"), namespace)  # a fresh namespace: no imports given
    assert namespace["env"].config.reward == "total_cost"


def test_the_learning_env_snippet_runs_on_its_own():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    snippet = next(block for block in blocks if "config=LEARNING_ENV" in block)
    namespace: dict = {}
    exec(compile(snippet, str(DOC), "exec"), namespace)
    config = namespace["env"].config
    assert (config.observation, config.reward, config.mask_mode) == (
        "extended", "cost_per_vehicle", "info",
    )  # fmt: skip
