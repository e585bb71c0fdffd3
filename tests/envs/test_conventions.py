"""What RL libraries expect of an env: flat infos, masks in each form, registration, PettingZoo."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test
from pettingzoo.utils.env import AECEnv
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from savmarl import ConfigError, fleet_v0
from savmarl.envs import (
    METRIC_NAMES,
    PLANNER_ID,
    ZONE_COUNTS,
    FleetPlannerEnv,
    RLlibMaskLayout,
    metrics_from_info,
)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # upstream style advice

N, A = 21, 4  # atlanta21 with the default k=4 nearest zones


def _layout(info: dict) -> dict:
    """Each key's type, and for arrays their dtype and shape: what a tensor spec is built from."""
    return {
        key: (type(value).__name__, getattr(value, "dtype", None), getattr(value, "shape", None))
        for key, value in info.items()
    }


def _assert_flat_and_numeric(info: dict, mask_key: str | None = None) -> None:
    for key, value in info.items():
        if key == mask_key:  # the planner's tuple mask, the form MultiDiscrete.sample takes
            assert isinstance(value, tuple) and all(m.dtype == np.int8 for m in value)
            continue
        assert type(value) in (int, float, np.ndarray), f"{key}: {type(value)}"
        if isinstance(value, np.ndarray):
            assert value.dtype != object and value.ndim <= 2, key


@pytest.mark.parametrize("mask_mode", ["dict", "info"])
@pytest.mark.parametrize("centralised", [False, True])
def test_infos_are_flat_numeric_and_keep_their_keys_from_reset_on(mask_mode, centralised):
    env = fleet_v0.parallel_env(mask_mode=mask_mode, centralised=centralised, episode_hours=3)
    mask_key = "action_mask" if centralised and mask_mode == "info" else None
    _, infos = env.reset(seed=0)
    expected = {agent: _layout(info) for agent, info in infos.items()}
    for info in infos.values():
        _assert_flat_and_numeric(info, mask_key)
        assert all(f"zone_{name}" in info for name in ZONE_COUNTS)
        assert all(f"metric_{name}" in info for name in METRIC_NAMES)
        assert info["elapsed_hours"] == 0 and info["metric_served"] == 0
    while env.agents:
        *_, infos = env.step({})
        assert {agent: _layout(info) for agent, info in infos.items()} == expected
    assert infos[env.possible_agents[0]]["elapsed_hours"] == 3


def test_the_gymnasium_planners_info_keeps_its_keys_and_rebuilds_the_metrics():
    env = FleetPlannerEnv(episode_hours=2)
    _, info = env.reset(seed=0)
    expected = _layout(info)
    _assert_flat_and_numeric(info, "action_mask")
    _, _, _, _, info = env.step(env.action_space.sample(mask=info["action_mask"]))
    assert _layout(info) == expected
    assert metrics_from_info(info) == env.core.last_metrics
    np.testing.assert_array_equal(info["zone_parked"], env.core.sim.parked_per_zone())


def test_no_two_agents_share_an_info_object():
    env = fleet_v0.parallel_env(mask_mode="info", episode_hours=3)
    _, infos = env.reset(seed=0)
    for _ in range(2):
        first, second = infos["zone_0"], infos["zone_1"]
        assert first is not second
        for key, value in first.items():
            if isinstance(value, np.ndarray):
                assert not np.shares_memory(value, second[key]), key
        first["zone_parked"][:] = -99  # a client that writes into its info hurts no one else
        first["added"] = 1
        assert (second["zone_parked"] >= 0).all() and "added" not in second
        *_, infos = env.step({})
        assert (infos["zone_0"]["zone_parked"] >= 0).all()


def test_the_planner_hands_out_the_mask_as_a_tuple_an_array_and_a_flat_vector():
    env = FleetPlannerEnv(episode_hours=4)
    _, info = env.reset(seed=1)
    for _ in range(4):
        stacked = np.stack(info["action_mask"])
        array = info["action_mask_array"]
        assert array.shape == (N, A) and array.dtype == np.int8
        np.testing.assert_array_equal(array, stacked)
        np.testing.assert_array_equal(array, env.core.mask())
        flat = env.action_masks()
        assert flat.shape == (N * A,) and flat.dtype == np.bool_
        np.testing.assert_array_equal(flat, stacked.reshape(-1).astype(bool))
        assert not flat.all()  # some zone may only stay: the mask says something
        action = env.action_space.sample(mask=info["action_mask"])
        _, _, _, _, info = env.step(action)
        assert info["illegal_actions"] == 0


def test_the_parallel_planner_gives_the_same_array_mask():
    env = fleet_v0.parallel_env(centralised=True, mask_mode="info", episode_hours=2)
    _, infos = env.reset(seed=0)
    info = infos["planner"]
    np.testing.assert_array_equal(info["action_mask_array"], np.stack(info["action_mask"]))
    assert not any(np.shares_memory(info["action_mask_array"], m) for m in info["action_mask"])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_batches_the_array_mask(mode):
    vec = gymnasium.make_vec(PLANNER_ID, num_envs=2, vectorization_mode=mode, episode_hours=3)
    try:
        _, infos = vec.reset(seed=0)
        assert infos["action_mask_array"].shape == (2, N, A)
        assert infos["action_mask_array"].dtype == np.int8
        assert infos["zone_parked"].shape == (2, N)
        _, rewards, _, _, infos = vec.step(np.zeros((2, N), np.int64))
        assert rewards.shape == (2,) and infos["metric_served"].shape == (2,)
    finally:
        vec.close()


REGISTRATION_SCRIPT = """
import sys
import gymnasium as gym
import savmarl

gym.register_envs(savmarl)
assert "savmarl.envs" not in sys.modules  # registered without loading the envs
env = gym.make("savmarl/FleetPlanner-v0", episode_hours=2)
observation, info = env.reset(seed=0)
print(type(env.unwrapped).__name__, observation.shape)
"""


def test_import_savmarl_is_all_gymnasium_make_needs():
    done = subprocess.run(
        [sys.executable, "-c", REGISTRATION_SCRIPT], capture_output=True, text=True, check=True
    )
    assert done.stdout.split() == ["FleetPlannerEnv", f"({3 * N},)"]


def test_state_and_step_before_reset_are_clear_errors():
    for centralised in (False, True):
        env = fleet_v0.parallel_env(centralised=centralised)
        with pytest.raises(RuntimeError, match=r"state\(\) before reset"):
            env.state()
        env.reset(seed=0)
        assert env.state().shape == (3 * N,)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset"):
        FleetPlannerEnv().step(np.zeros(N, np.int64))


def test_max_cycles_is_the_episode_length():
    env = fleet_v0.parallel_env(max_cycles=5)
    assert env.config.episode_hours == env.max_cycles == 5
    assert fleet_v0.parallel_env(max_cycles=5, episode_hours=5).config.episode_hours == 5
    with pytest.raises(ConfigError, match="max_cycles"):
        fleet_v0.parallel_env(max_cycles=5, episode_hours=6)
    max_cycles_test(fleet_v0)


def _samples(env, seed: int) -> list[int]:
    env.reset(seed=seed)
    return [int(env.action_space(agent).sample()) for agent in env.possible_agents]


def test_reset_seeds_the_action_spaces_and_leaves_the_episode_alone():
    first, second = fleet_v0.parallel_env(), fleet_v0.parallel_env()
    assert first.action_space("zone_0") is first.action_space("zone_0")
    assert _samples(first, 3) == _samples(second, 3)
    assert _samples(first, 3) != _samples(first, 4)
    first.reset(seed=3)
    draws = [[int(first.action_space("zone_0").sample()) for _ in range(20)] for _ in range(2)]
    first.reset(seed=3)
    again = [int(first.action_space("zone_0").sample()) for _ in range(20)]
    assert again == draws[0] != draws[1]  # reseeded at reset, not merely created seeded
    # the same seed gives the same clients, however the action spaces were sampled
    first.reset(seed=8)
    _, infos = second.reset(seed=8)
    for _ in range(20):
        first.action_space("zone_2").sample()
    a = first.step({})[4]["zone_0"]
    b = second.step({})[4]["zone_0"]
    assert metrics_from_info(a) == metrics_from_info(b)


def test_raw_env_is_the_unwrapped_aec_env():
    raw = fleet_v0.raw_env(episode_hours=4)
    assert isinstance(raw, AECEnv) and not isinstance(raw, OrderEnforcingWrapper)
    assert isinstance(fleet_v0.env(), OrderEnforcingWrapper)
    raw.reset(seed=0)
    api_test(raw, num_cycles=4)


def test_the_rllib_layout_renames_the_observation_key_only():
    env = RLlibMaskLayout(fleet_v0.parallel_env(mask_mode="dict", episode_hours=3))
    space = env.observation_space("zone_4")
    assert sorted(space.spaces) == ["action_mask", "observations"]
    observations, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents
    for obs in observations.values():
        assert space.contains(obs)
        assert obs["action_mask"].shape == (A,)
    parallel_api_test(RLlibMaskLayout(fleet_v0.parallel_env(episode_hours=30)), num_cycles=30)
    with pytest.raises(ConfigError, match="mask_mode"):
        RLlibMaskLayout(fleet_v0.parallel_env(mask_mode="info"))
    with pytest.raises(ConfigError, match="decision"):
        RLlibMaskLayout(fleet_v0.parallel_env(decision="distribution"))
