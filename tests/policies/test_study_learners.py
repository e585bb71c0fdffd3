"""The study's learners done well: DQN starting from "stay", REINFORCE with several updates
an episode, batches of episodes and a learned value baseline."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from savmarl.envs.planner import action_table, stay_actions
from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_learner
from savmarl.policies.settings import LEARNING_ENV
from savmarl.policies.training import train
from savmarl.scenario import get_builtin
from tests.policies.test_learners import one_way_city

ENV = LEARNING_ENV.replace(actions="all")


@pytest.mark.parametrize("sharing", ["centralised", "shared", "independent"])
@pytest.mark.parametrize("actions", ["nearest", "all"])
def test_dqn_starts_from_stay_in_every_zone(sharing, actions):
    scenario = get_builtin("atlanta21")
    table = action_table(scenario, actions, 4)
    stay = stay_actions(table)
    mask = np.ones(table.shape, np.int8)
    states = np.random.default_rng(1).random((5, 6 * 21 + 5)).astype(np.float32) * 3
    for algorithm in ("dqn", "ddqn"):
        config = LearnerConfig(algorithm=algorithm, sharing=sharing)
        learner = make_learner(21, table.shape[1], config, states.shape[1], stay)
        for state in states:
            np.testing.assert_array_equal(learner.greedy(state, mask), stay)
    # without the option the initial greedy actions are the network's accident (the shared
    # head, one for all zones, may happen to favour index 0 everywhere)
    if sharing == "shared":
        return
    plain = make_learner(21, table.shape[1], LearnerConfig(sharing=sharing,
                         start_from_stay=False), states.shape[1], stay)  # fmt: skip
    assert any((plain.greedy(s, mask) != stay).any() for s in states)


def _saved_learner(scenario, config, path):
    train(scenario, config, env=ENV, checkpoint=path)
    return load_checkpoint(path)["learner"]


@pytest.mark.parametrize(("hours", "updates"), [(24, 4), (48, 2), (10, 10), (168, 2)])
def test_reinforce_takes_one_step_per_chunk_of_hours(tmp_path, hours, updates):
    # 2 episodes of 48 hours: 2, 1, 5 and 1 chunks each
    config = LearnerConfig(
        algorithm="reinforce", weeks=2, episode_hours=48, update_hours=hours, eval_weeks=0
    )
    assert _saved_learner(one_way_city(), config, tmp_path / "run.pt")["updates"] == updates


def test_a_batch_of_episodes_waits_for_its_last_episode(tmp_path):
    scenario = one_way_city()
    # one 24-hour chunk per episode, learnt once both episodes of a batch are in
    for weeks, updates, pending in ((1, 0, 1), (2, 2, 0), (3, 2, 1)):
        config = LearnerConfig(
            algorithm="reinforce", weeks=weeks, episode_hours=24, episodes_per_batch=2,
            eval_weeks=0,
        )  # fmt: skip
        saved = _saved_learner(scenario, config, tmp_path / f"weeks{weeks}.pt")
        assert (saved["updates"], len(saved["pending"])) == (updates, pending)


@pytest.mark.parametrize("baseline", ["value", "hour"])
def test_reinforce_batches_and_value_baseline_resume_bit_for_bit(tmp_path, baseline):
    """Pending episodes and the value network are in the checkpoint: training in two sittings
    ends exactly as in one."""
    scenario = one_way_city()
    values = dict(algorithm="reinforce", episode_hours=24, episodes_per_batch=2,
                  update_hours=8, baseline=baseline, eval_every=1, eval_weeks=1)  # fmt: skip
    whole = train(scenario, LearnerConfig(weeks=3, **values), env=ENV)
    path = tmp_path / "run.pt"
    # the first sitting: stop after week 1 by raising from the week callback
    with pytest.raises(KeyboardInterrupt):

        def stop(record):
            if record.week == 0:
                raise KeyboardInterrupt

        train(scenario, LearnerConfig(weeks=3, **values), env=ENV, checkpoint=path, on_week=stop)
    assert len(load_checkpoint(path)["learner"]["pending"]) == 1
    second = train(scenario, LearnerConfig(weeks=3, **values), env=ENV, checkpoint=path)
    # repr: exact floats, and a nan (no loss yet) equal to itself
    assert repr(second.weeks) == repr(whole.weeks)
    assert second.evaluations == whole.evaluations
    if baseline == "value":
        saved = load_checkpoint(path)["learner"]["value"]
        assert all(torch.isfinite(t).all() for t in saved.values())
