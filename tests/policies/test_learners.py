"""DQN, Double DQN and REINFORCE: targets and losses on hand-made batches, networks,
checkpoints that resume bit for bit, numerical safety, and learning on a city whose optimal
relocation is known."""

from __future__ import annotations

import csv
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from savmarl import ConfigError, Scenario, ValueOfTime
from savmarl.envs.core import EnvConfig
from savmarl.envs.planner import action_table
from savmarl.envs.rollout import run_policy
from savmarl.policies import PolicyContext, make_policy
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.learners import (
    DQNLearner,
    discounted_returns,
    dqn_targets,
    reinforce_advantages,
    reinforce_loss,
)
from savmarl.policies.learning import TrainingError
from savmarl.policies.networks import ZoneNetwork
from savmarl.policies.replay import ReplayBuffer
from savmarl.policies.settings import LEARNING_ENV
from savmarl.policies.training import train
from tests.policies.resuming import whole_and_resumed


# ---------------------------------------------------------------- targets and losses
def test_dqn_and_double_dqn_targets_by_hand():
    rewards = torch.tensor([1.0])
    next_target = torch.tensor([[[1.0, 5.0], [3.0, 2.0]]])  # (B=1, n=2, A=2)
    next_online = torch.tensor([[[4.0, 0.0], [0.0, 9.0]]])
    allowed = torch.ones(1, 2, 2, dtype=torch.int8)
    # DQN: 1 + 0.5 * max_a Q_target = 1 + 0.5 * (5, 3)
    dqn = dqn_targets(rewards, next_online, next_target, allowed, 0.5, double=False)
    assert dqn.tolist() == [[3.5, 2.5]]
    # Double DQN: the online argmax (0, 1), valued by the target network: (1, 2)
    ddqn = dqn_targets(rewards, next_online, next_target, allowed, 0.5, double=True)
    assert ddqn.tolist() == [[1.5, 2.0]]
    # a masked action is never the target's choice: zone 0 may only take action 0
    mask = torch.tensor([[[1, 0], [1, 1]]], dtype=torch.int8)
    assert dqn_targets(rewards, next_online, next_target, mask, 0.5, False).tolist() == [[1.5, 2.5]]


ALL_ZONES = EnvConfig(actions="all")


def test_discounted_returns_by_hand():
    assert discounted_returns(np.array([1.0, 2.0, 3.0]), 0.5).tolist() == [2.75, 3.5, 3.0]


def test_reinforce_loss_and_per_hour_baseline_by_hand():
    log_probs = torch.log(torch.tensor([0.5, 0.25]))
    loss = reinforce_loss(log_probs, torch.tensor([1.0, -1.0]))
    assert float(loss) == pytest.approx(-(math.log(0.5) - math.log(0.25)) / 2)
    first = np.array([-10.0, -4.0])
    advantages, baseline = reinforce_advantages(first, None)
    assert advantages.tolist() == [0.0, 0.0] and baseline.tolist() == first.tolist()
    second = np.array([-8.0, -5.0])  # better than the baseline early, worse late
    advantages, baseline = reinforce_advantages(second, baseline, rate=0.5)
    assert advantages.tolist() == pytest.approx([4 / 3, -2 / 3])  # (2, -1) / its std 1.5
    assert baseline.tolist() == [-9.0, -4.5]


def test_replay_buffer_is_a_ring_and_round_trips():
    buffer = ReplayBuffer(capacity=3, state_dim=2, n_zones=1, n_actions=2)
    for i in range(5):
        buffer.add(np.full(2, i), np.array([i % 2]), -i, np.full(2, i + 1), np.ones((1, 2)))
    assert len(buffer) == 3 and buffer.position == 2
    assert sorted(buffer.rewards.tolist()) == [-4.0, -3.0, -2.0]  # the oldest two are gone
    copy = ReplayBuffer(capacity=3, state_dim=2, n_zones=1, n_actions=2)
    copy.load_state_dict(buffer.state_dict())
    batch, copied = (b.sample(8, np.random.default_rng(1)) for b in (buffer, copy))
    for key in batch:
        np.testing.assert_array_equal(batch[key], copied[key])


# ---------------------------------------------------------------- networks
@pytest.mark.parametrize("sharing", ["centralised", "shared", "independent"])
def test_networks_give_per_zone_outputs(sharing):
    network = ZoneNetwork(n_zones=5, n_actions=4, sharing=sharing)
    assert network(torch.rand(7, 15)).shape == (7, 5, 4)


def test_the_centralised_network_is_the_studys():
    network = ZoneNetwork(n_zones=21, n_actions=4, sharing="centralised")
    linear = [m for m in network.body if isinstance(m, torch.nn.Linear)]
    shapes = [(m.in_features, m.out_features) for m in linear]
    assert shapes == [(63, 120), (120, 120), (120, 84)]  # 3n -> 120 -> 120 -> n x A
    assert sum(isinstance(m, torch.nn.ReLU) for m in network.body) == 2


def test_shared_weights_see_the_zone_identity_and_independent_weights_are_separate():
    states = torch.rand(3, 9)
    shared = ZoneNetwork(n_zones=3, n_actions=2, sharing="shared")
    out = shared(states)
    assert not torch.allclose(out[:, 0], out[:, 1])  # same state, different one-hot
    independent = ZoneNetwork(n_zones=3, n_actions=2, sharing="independent")
    before = independent(states)
    with torch.no_grad():
        independent.body[0].weight[1] += 1.0  # only zone 1's first layer
    after = independent(states)
    assert torch.equal(before[:, 0], after[:, 0]) and torch.equal(before[:, 2], after[:, 2])
    assert not torch.equal(before[:, 1], after[:, 1])


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("algorithm", "td3"),
        ("sharing", "mixed"),
        ("weeks", 0),
        ("gamma", 1.5),
        ("gamma", float("nan")),
        ("learning_rate", 0.0),
        ("batch_size", 2.5),
        ("epsilon_end", -0.1),
        ("hidden", (120, 0)),
        ("hidden", [120]),
        ("device", "tpu"),
        ("baseline", "yes"),
        ("seed", -1),
        ("target_tau", 1.5),
        ("target_tau", -0.1),
        ("learning_rate_decay", 0.0),
        ("learning_rate_decay", 2.0),
    ],
)
def test_invalid_hyperparameters_are_rejected_before_training(field, value):
    with pytest.raises(ConfigError) as error:
        LearnerConfig(**{field: value})
    assert error.value.field == field


def test_cuda_without_a_gpu_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(ConfigError, match="no CUDA device"):
        config = LearnerConfig(device="cuda", weeks=1, episode_hours=2)
        train(one_way_city(), config, env=ALL_ZONES)


# ---------------------------------------------------------------- the one-way city
def one_way_city(vot: float = 30.0) -> Scenario:
    """Every trip goes from zone 1 ("uphill") to zone 0; vehicles pile up downhill.

    Staying leaves each client a 10-minute pick-up from zone 0; sending zone 0's free
    vehicles back to zone 1 (and keeping zone 1's) cuts it to 2 minutes. That is the optimal
    relocation: destinations (1, 1).
    """
    demand = np.zeros((168, 2, 2))
    demand[:, 1, 0] = 6.0
    return Scenario(
        name="one_way",
        zone_ids=(0, 1),
        zone_names=("downhill", "uphill"),
        centroids_km=[[0.0, 0.0], [4.0, 0.0]],
        travel_time_min=np.broadcast_to(np.where(np.eye(2) == 1, 2.0, 10.0), (24, 2, 2)),
        distance_km=np.where(np.eye(2) == 1, 1.0, 5.0),
        demand_per_hour=demand,
        parking_spaces=[5, 5],
        parking_fee_per_hour=[1.0, 1.0],
        fleet_size=3,
        initial_vehicles=[2, 1],
        value_of_time=ValueOfTime("fixed", vot, 0.0),
        energy_cost_per_km=0.1,
        max_wait_min=60.0,
    )


class FixedDestinations:
    def __init__(self, actions: list[int]) -> None:
        self.actions = np.array(actions)

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation, mask, info) -> np.ndarray:
        return self.actions


def evaluate(policy, scenario: Scenario) -> float:
    """Mean weekly reward over three seeds, "all zones" actions."""
    runs = [run_policy(scenario, policy, weeks=1, seed=s, actions="all") for s in range(3)]
    return float(np.mean([r.weekly_rewards[0] for r in runs]))


LEARNING_BUDGET = {
    "dqn": dict(weeks=40, learning_rate=1e-3),
    "ddqn": dict(weeks=40, learning_rate=1e-3),
    "reinforce": dict(weeks=150, learning_rate=5e-3),
}


ONE_WAY_CASES = [
    *[(a, "centralised", "study") for a in ("dqn", "ddqn", "reinforce")],
    *[pytest.param(a, s, "study", marks=pytest.mark.slow) for a in ("dqn", "ddqn", "reinforce")
      for s in ("shared", "independent")],
    *[(a, "centralised", "learning") for a in ("dqn", "ddqn", "reinforce")],
]  # fmt: skip
"""Every learner and sharing on the study's env (its observation and reward); the planners
also on the learners' default env (the extended observation, dollars per vehicle). The zone
agents' cases are slow (about 15 s each) and run with ``-m slow``."""


@pytest.mark.parametrize(("algorithm", "sharing", "env"), ONE_WAY_CASES)
def test_learners_beat_stay_and_random_on_the_one_way_city(algorithm, sharing, env, tmp_path):
    """Each learner finds the known optimal relocation within a small budget."""
    scenario = one_way_city()
    table = action_table(scenario, "all")
    context = PolicyContext(scenario, table)
    stay = evaluate(make_policy("stay", context), scenario)
    random = evaluate(make_policy("random", context), scenario)
    optimal = evaluate(FixedDestinations([1, 1]), scenario)
    assert optimal > random > stay  # the city is what its docstring says
    config = LearnerConfig(
        algorithm=algorithm, sharing=sharing, episode_hours=24, learning_starts=100,
        target_update_every=100, epsilon_fraction=0.5, buffer_size=5_000,
        **LEARNING_BUDGET[algorithm],
    )  # fmt: skip
    checkpoint = tmp_path / "checkpoint.pt"
    train_env = ALL_ZONES if env == "study" else LEARNING_ENV.replace(actions="all")
    train(scenario, config, env=train_env, checkpoint=checkpoint)
    learned = evaluate(make_policy(algorithm, PolicyContext(scenario, table, checkpoint)), scenario)
    # "clearly": at least 80% of the way from random to optimal
    assert learned >= random + 0.8 * (optimal - random), (learned, stay, random, optimal)


# ---------------------------------------------------------------- stable learning
def _dqn_learner(**options) -> DQNLearner:
    config = LearnerConfig(weeks=2, episode_hours=10, learning_starts=4, batch_size=4,
                           hidden=(8,), **options)  # fmt: skip
    return DQNLearner(3, 2, config)


def _observe(learner: DQNLearner, steps: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    mask = np.ones((3, 2), np.int8)
    for _ in range(steps):
        state = rng.random(learner.state_dim).astype(np.float32)
        actions = learner.act(state, mask)
        learner.observe(state, mask, actions, float(rng.normal()), state, mask, False)


def _weights(network: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in network.parameters()]


def test_polyak_targets_move_a_share_of_the_way_after_every_update():
    learner = _dqn_learner(target_tau=0.25, target_update_every=1)
    _observe(learner, 5)  # 2 updates (steps 4 and 5)
    before, online_before = _weights(learner.target), _weights(learner.network)
    _observe(learner, 1, seed=1)
    online = _weights(learner.network)
    assert any(not torch.equal(a, b) for a, b in zip(online_before, online, strict=True))
    for old, new, now in zip(before, _weights(learner.target), online, strict=True):
        torch.testing.assert_close(new, old + 0.25 * (now - old))
    # hard copies, the default, renew the target only every target_update_every steps
    hard = _dqn_learner(target_update_every=100)
    start = _weights(hard.target)
    _observe(hard, 20)
    assert all(torch.equal(a, b) for a, b in zip(start, _weights(hard.target), strict=True))


def test_the_learning_rate_decays_linearly_to_its_share_at_the_runs_end():
    learner = _dqn_learner(learning_rate=1e-2, learning_rate_decay=0.1)
    rates = []
    for _ in range(20):  # the run's 2 weeks of 10 steps
        _observe(learner, 1)
        rates.append(learner.optimizer.param_groups[0]["lr"])
    assert rates[0] == 1e-2  # no update yet before learning_starts
    assert all(a >= b for a, b in zip(rates, rates[1:], strict=False))
    assert rates[-1] == pytest.approx(1e-3)
    assert rates[9] == pytest.approx(1e-2 * (1 - 0.9 * 10 / 20))
    constant = _dqn_learner(learning_rate=1e-2)
    _observe(constant, 20)
    assert constant.optimizer.param_groups[0]["lr"] == 1e-2


def test_a_run_with_polyak_targets_and_a_decay_resumes_to_the_same_weights(tmp_path):
    config = LearnerConfig(weeks=3, episode_hours=24, learning_starts=10, batch_size=8,
                           hidden=(8,), target_tau=0.05, learning_rate_decay=0.2,
                           eval_weeks=0)  # fmt: skip
    scenario = one_way_city()
    whole, resumed = whole_and_resumed(tmp_path, scenario, config, ALL_ZONES, 1)
    cut = tmp_path / "cut.pt"
    assert [r.loss for r in resumed.weeks] == [r.loss for r in whole.weeks]
    ends = [load_checkpoint(path)["learner"] for path in (tmp_path / "whole.pt", cut)]
    for part in ("network", "target"):
        for name, tensor in ends[0][part].items():
            assert torch.equal(tensor, ends[1][part][name]), (part, name)
    assert ends[0]["optimizer"]["param_groups"][0]["lr"] < config.learning_rate


def test_the_stability_options_leave_the_ids_of_older_runs_alone():
    assert {"target_tau", "learning_rate_decay"}.isdisjoint(LearnerConfig().as_dict())
    changed = LearnerConfig(target_tau=0.01, learning_rate_decay=0.5).as_dict()
    assert (changed["target_tau"], changed["learning_rate_decay"]) == (0.01, 0.5)
    assert LearnerConfig.from_dict(changed) == LearnerConfig(
        target_tau=0.01, learning_rate_decay=0.5
    )


# ---------------------------------------------------------------- numerical safety
def test_a_non_finite_reward_stops_training_naming_the_step():
    scenario = one_way_city(vot=1e308)  # a wait costs more than a float can hold
    with pytest.raises(TrainingError, match=r"the reward is -inf at training step \d+"):
        train(scenario, LearnerConfig(weeks=1, episode_hours=24, learning_starts=1), env=ALL_ZONES)


# ---------------------------------------------------------------- checkpoints
def test_a_trained_policy_needs_a_matching_checkpoint(tmp_path):
    scenario = one_way_city()
    checkpoint = tmp_path / "dqn.pt"
    train(scenario, LearnerConfig(weeks=1, episode_hours=4), env=ALL_ZONES, checkpoint=checkpoint)
    table = action_table(scenario, "all")
    with pytest.raises(ConfigError, match="checkpoint path"):
        make_policy("dqn", PolicyContext(scenario, table))
    with pytest.raises(ConfigError, match="a reinforce checkpoint, not dqn"):
        make_policy("reinforce", PolicyContext(scenario, table, checkpoint))
    with pytest.raises(ConfigError, match="2 zones x 1 actions"):
        make_policy("dqn", PolicyContext(scenario, table[:, :1], checkpoint))
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(checkpoint.read_bytes()[:100])
    with pytest.raises(Exception, match="unreadable"):
        load_checkpoint(damaged)


def _train_command(out, weeks: int, algorithm: str) -> list[str]:
    return [
        sys.executable, "-m", "savmarl.cli", "train", algorithm, "--weeks", str(weeks),
        "--seed", "3", "--out", str(out), "--quiet", "--set", "eval_every=2",
        "--set", "eval_weeks=1", "--set", "validation_weeks=1",
    ]  # fmt: skip


def _weeks_done(out) -> int:
    try:
        with open(out / "weeks.csv") as handle:
            return max(0, sum(1 for _ in handle) - 1)
    except FileNotFoundError:
        return 0


# REINFORCE's pending episodes resuming across sittings is also checked in-process
# (test_study_learners), so its kill test runs with the slow ones
@pytest.mark.parametrize("algorithm", ["dqn", pytest.param("reinforce", marks=pytest.mark.slow)])
def test_a_killed_training_run_resumes_bit_for_bit(tmp_path, algorithm):
    weeks = 5
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run(_train_command(whole, weeks, algorithm), check=True, timeout=600)
    process = subprocess.Popen(_train_command(killed, weeks, algorithm))
    deadline = time.time() + 300
    # kill it after week 3, once DQN's updates have begun (learning_starts = 500 steps)
    while _weeks_done(killed) < 3 and time.time() < deadline and process.poll() is None:
        time.sleep(0.05)
    if process.poll() is not None:
        pytest.fail("the run finished before it could be killed")
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    done_when_killed = _weeks_done(killed)
    assert 3 <= done_when_killed < weeks
    subprocess.run(_train_command(killed, weeks, algorithm), check=True, timeout=600)
    for name in ("weeks.csv", "evaluation.csv", "validation.csv"):
        with open(whole / name) as a, open(killed / name) as b:
            assert list(csv.reader(a)) == list(csv.reader(b)), name
    with open(whole / "evaluation.csv") as handle:  # after weeks 2, 4 and 5
        assert [row["after_week"] for row in csv.DictReader(handle)] == ["2", "4", "5"]
    saved = [load_checkpoint(d / "checkpoint.pt")["learner"] for d in (whole, killed)]
    for name, tensor in saved[0]["network"].items():
        assert torch.equal(tensor, saved[1]["network"][name]), name
    assert saved[0]["rng"] == saved[1]["rng"]
    assert not list(killed.glob("*.tmp")) and not list(killed.glob(".*.tmp"))
