"""The algorithm registry (`savmarl.policies.algorithms`): each entry is what savmarl runs.

Training, the trained policies, tuning, the experiments and every check of what an algorithm
supports read its entry; these tests check each entry against the classes and config it names,
and that no source outside the registry tells the algorithms apart by comparing their names.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from savmarl import ConfigError
from savmarl.envs.core import EnvConfig
from savmarl.policies import POLICIES, policy_class, trained_policies
from savmarl.policies.algorithms import (
    ALGORITHM_NAMES,
    ALGORITHMS,
    COMMON_SPACE,
    STUDY_ALGORITHMS,
    check_supported,
)
from savmarl.policies.config import LearnerConfig
from savmarl.policies.factory import make_env, make_learner
from savmarl.policies.learned import TrainedPolicy
from savmarl.policies.learning import Learner, TorchLearner
from savmarl.vocabulary import DECISIONS, NETWORKS, SHARING
from tests.name_scan import name_comparisons, name_comparisons_under
from tests.policies.test_learners import one_way_city

ROOT = Path(__file__).resolve().parents[2]
CONFIG_FIELDS = {f.name for f in dataclasses.fields(LearnerConfig)}


def test_the_registry_names_the_study_s_learners_first():
    assert ALGORITHM_NAMES == ("dqn", "ddqn", "reinforce", "ppo", "vdn", "a2c", "sac")
    assert STUDY_ALGORITHMS == ("dqn", "ddqn", "reinforce")


@pytest.mark.parametrize("name", ALGORITHM_NAMES)
def test_each_entry_s_learner_is_built_and_offers_the_interface(name):
    entry = ALGORITHMS[name]
    config = LearnerConfig(algorithm=name, weeks=1, episode_hours=2, network=entry.networks[0])
    learner = make_learner(
        2, 2, config, 6, np.zeros(2, np.int64), decision=entry.decisions[0],
        scenario=one_way_city(),
    )  # fmt: skip
    assert type(learner) is entry.learner_class()
    assert isinstance(learner, Learner) and isinstance(learner, TorchLearner)
    state = np.zeros(6, np.float32)
    mask = np.ones((2, 2), np.int8)
    assert learner.greedy(state, mask).shape == (2,)
    assert isinstance(learner.exploration(), float)


@pytest.mark.parametrize("name", ALGORITHM_NAMES)
def test_each_entry_s_policy_plays_its_checkpoints(name):
    assert name in trained_policies()
    assert POLICIES[name].target == ALGORITHMS[name].policy
    played = policy_class(name)
    assert issubclass(played, TrainedPolicy)
    assert played.algorithm == name and played.name == name
    assert policy_class(name) is played  # one class per algorithm, made once


@pytest.mark.parametrize("name", ALGORITHM_NAMES)
def test_each_entry_s_config_section_and_search_space_are_learner_config_fields(name):
    entry = ALGORITHMS[name]
    assert set(entry.section) <= CONFIG_FIELDS
    assert set(entry.search_space) <= set(COMMON_SPACE) | set(entry.section)
    assert set(COMMON_SPACE) <= set(entry.search_space)
    assert set(entry.decisions) <= set(DECISIONS) and entry.decisions
    assert set(entry.sharing) <= set(SHARING) and entry.sharing
    assert set(entry.networks) <= set(NETWORKS) and entry.networks


def test_no_config_field_is_an_algorithm_s_own_unless_a_section_names_it():
    """A field only one algorithm reads belongs in its section, so that the docs and tuning
    say whose it is; the rest are common to every learner."""
    sections = {field for entry in ALGORITHMS.values() for field in entry.section}
    common = CONFIG_FIELDS - sections
    expected = {"algorithm", "sharing", "weeks", "episode_hours", "seed", "device", "hidden",
                "gamma", "learning_rate", "reward_scale", "max_grad_norm", "start_from_stay",
                "eval_every", "eval_weeks", "validation_weeks"}  # fmt: skip
    assert common == expected


def test_what_an_algorithm_does_not_learn_is_refused_naming_the_option():
    with pytest.raises(ConfigError, match=r"^decision: got 'rebalance', expected one of "):
        check_supported("dqn", decision="rebalance")
    with pytest.raises(ConfigError, match="'graph' is learnt by ppo"):
        LearnerConfig(algorithm="vdn", network="graph")
    with pytest.raises(ConfigError, match="'distribution' is learnt by ppo"):
        make_env(one_way_city(), LearnerConfig(algorithm="reinforce"), EnvConfig(
            actions="all", decision="distribution"))  # fmt: skip
    assert check_supported("ppo", decision="rebalance", network="graph") is ALGORITHMS["ppo"]


def test_an_unknown_algorithm_is_one_clear_error():
    with pytest.raises(ConfigError, match="algorithm: got 'td3'"):
        LearnerConfig(algorithm="td3")


# ---------------------------------------------------------------- no algorithm names outside
def test_the_scan_finds_comparisons_against_algorithm_names():
    source = """
if config.algorithm == "ppo": pass
if config.algorithm in ("ppo", "vdn"): pass
learner = ReinforceLearner if config.algorithm == "reinforce" else DQNLearner
NAMES = {"dqn": "DQN"}
algorithm: str = "dqn"
"""
    lines = [line for line, _ in name_comparisons(source, ALGORITHM_NAMES, "ALGORITHM_NAMES")]
    assert lines == [2, 3, 4]


def test_no_source_outside_the_registry_compares_algorithm_names():
    found = name_comparisons_under(
        ROOT, ALGORITHM_NAMES, "ALGORITHM_NAMES", "policies/algorithms.py"
    )
    excess = [
        f"{name}:{line}: compares against {names}; ask the algorithm's registry entry"
        for name, hits in found.items()
        for line, names in hits
    ]
    assert not excess, "\n".join(excess)
