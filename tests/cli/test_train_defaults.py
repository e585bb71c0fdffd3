"""``savmarl train ALGORITHM``'s defaults: the algorithm's best verified way to learn, read
from its shipped ``best-ALGORITHM`` configuration; the study's arm one ``--config study``
away; every option still over them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from savmarl.cli import build_parser
from savmarl.cli.train import resolve_run
from savmarl.policies.algorithms import ALGORITHM_NAMES, ALGORITHMS
from savmarl.policies.config import LearnerConfig
from savmarl.policies.settings import (
    LEARNING_ENV,
    LEARNING_LEARNER,
    best_config,
    read_settings,
)
from tests.commands import in_process

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
TINY = ["--scenario", str(TINY3), "--k", "2", "--weeks", "1", "--quiet", "--no-tensorboard",
        "--set", "learner.episode_hours=6", "--set", "learner.eval_weeks=1"]  # fmt: skip
"""A one-week run of 6 hours on tiny3: options that leave sharing and validation_weeks alone."""


def resolved(*argv: str) -> LearnerConfig:
    args = build_parser().parse_args(["train", *argv, "--out", "unused"])
    return resolve_run(args, LEARNING_ENV)[0]


def test_train_dqn_with_no_options_records_the_shared_agents_chosen_on_validation(tmp_path):
    out = tmp_path / "run"
    assert in_process("train", "dqn", *TINY, "--out", out) == 0
    learner = json.loads((out / "config.json").read_text("utf-8"))["learner"]
    assert learner["sharing"] == "shared"
    assert learner["validation_weeks"] == 5
    assert (out / "validation.csv").exists()  # the validation weeks were played


def test_the_defaults_are_the_shipped_best_configuration_and_nothing_else():
    config = resolved("dqn")
    shipped = LEARNING_LEARNER.merged(read_settings(best_config("dqn")))
    assert config == shipped.learner_config(algorithm="dqn")
    assert config.sharing == "shared" and config.validation_weeks == 5


def test_config_study_gives_the_studys_centralised_arm():
    config = resolved("dqn", "--config", "study")
    assert config.sharing == "centralised"
    assert config.start_from_stay is False  # the study's learner, from random weights
    args = build_parser().parse_args(["train", "dqn", "--config", "study", "--out", "unused"])
    env = resolve_run(args, LEARNING_ENV)[1]
    assert (env.observation, env.reward) == ("study", "paper")


def test_explicit_options_override_the_best_configuration():
    assert resolved("dqn", "--sharing", "independent").sharing == "independent"
    config = resolved("dqn", "--set", "learner.validation_weeks=0", "--set", "sharing=centralised")
    assert (config.sharing, config.validation_weeks) == ("centralised", 0)
    # a file of the user's replaces the shipped best configuration, not the validation choice
    assert resolved("dqn", "--config", "study").validation_weeks == 5


@pytest.mark.parametrize("algorithm", ALGORITHM_NAMES)
def test_an_algorithm_without_a_best_configuration_trains_on_the_library_defaults(algorithm):
    config = resolved(algorithm)
    # an algorithm that learns on one network only (the graph learners) gets that one
    networks = ALGORITHMS[algorithm].networks
    only = {"network": networks[0]} if len(networks) == 1 else {}
    expected = LEARNING_LEARNER.merged(read_settings(best_config(algorithm)))
    assert config == expected.learner_config(algorithm=algorithm, **only)
    if best_config(algorithm) is None:
        assert config == LearnerConfig(algorithm=algorithm, validation_weeks=5, **only)


def test_a_set_of_another_algorithm_s_field_is_refused_and_a_shared_file_is_not():
    from savmarl.errors import ConfigError

    assert resolved("ppo", "--set", "learner.ppo_epochs=3").ppo_epochs == 3
    assert resolved("a2c", "--set", "learner.simplex_head=logistic_normal").simplex_head == (
        "logistic_normal"
    )
    for algorithm, setting in (("sac", "learner.ppo_epochs=3"),
                               ("sac", "learner.simplex_head=logistic_normal"),
                               ("dqn", "learner.update_hours=24")):  # fmt: skip
        field = setting.split("=")[0]
        with pytest.raises(ConfigError, match=f"{field}.*{algorithm} does not read it"):
            resolved(algorithm, "--set", setting)
    # the study's file holds REINFORCE's fields and serves DQN too
    assert resolved("dqn", "--config", "study").update_hours == 168
