"""``--config FILE.toml`` and ``--set key=value``: every learner field and env option
reachable, every bad key or value one line naming where it came from."""

from __future__ import annotations

import dataclasses

import pytest

from savmarl.cli import main
from savmarl.errors import ConfigError, SavmarlError
from savmarl.policies.config import LearnerConfig
from savmarl.policies.settings import (
    ENV_KEYS,
    LEARNER_KEYS,
    LEARNING_ENV,
    read_settings,
    settings_toml,
    shipped_configs,
)
from savmarl.scenario import HOURS_PER_WEEK


def test_a_file_and_sets_resolve_in_order(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(
        '[learner]\ngamma = 0.5\nhidden = [32, 16]\n[env]\nobservation = "study"\nk = 6\n',
        encoding="utf-8",
    )
    settings = read_settings(path, ["learner.gamma=0.7", "reward=paper", "batch_size=8"])
    config = settings.learner_config(algorithm="ddqn")
    assert (config.algorithm, config.gamma, config.hidden, config.batch_size) == (
        "ddqn", 0.7, (32, 16), 8,
    )  # fmt: skip
    env = settings.env_config(LEARNING_ENV)
    assert (env.observation, env.reward, env.k) == ("study", "paper", 6)


def test_bare_keys_at_the_top_of_a_file(tmp_path):
    path = tmp_path / "flat.toml"
    path.write_text('gamma = 0.25\nobservation = "extended"\nstart_from_stay = false\n', "utf-8")
    settings = read_settings(path)
    assert settings.learner_values() == {"gamma": 0.25, "start_from_stay": False}
    assert settings.env_values() == {"observation": "extended"}


def test_every_learner_field_and_env_option_is_a_key():
    assert set(LEARNER_KEYS) == {f.name for f in dataclasses.fields(LearnerConfig)}
    for name in ("actions", "k", "decision", "move_parked", "reward", "observation"):
        assert name in ENV_KEYS
    # an int where a float is expected is read as the float
    assert read_settings(None, ["learning_rate=1"]).learner_values() == {"learning_rate": 1.0}


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("gama=0.5", r"--set gama=0.5: key: got 'gama'"),
        ("learner.gamma=2", r"learner.gamma: got 2.0, expected a number in \[0.0, 1.0\]"),
        ("learner.gamma=fast", r"learner.gamma: got 'fast', expected a number"),
        ("env.observation=pixels", r"env.observation: got 'pixels'"),
        ("env.mask_mode=dict", r"run-owned"),
        ("hidden=[0]", r"learner.hidden"),
        ("start_from_stay=1", r"learner.start_from_stay: got 1, expected true or false"),
        ("baseline=learnt", r"learner.baseline: got 'learnt'"),
        ("noequals", r"--set: got 'noequals', expected key=value"),
    ],
)
def test_bad_settings_are_one_error_naming_key_value_and_expected(text, pattern):
    with pytest.raises(ConfigError, match=pattern):
        read_settings(None, [text])


def test_a_bad_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[learner]\ngamma = 3\n", "utf-8")
    with pytest.raises(ConfigError, match=r"bad.toml: learner.gamma: got 3.0"):
        read_settings(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("gamma = = 1\n", "utf-8")
    with pytest.raises(SavmarlError, match="broken.toml: not valid TOML"):
        read_settings(broken)
    with pytest.raises(SavmarlError, match="no such file"):
        read_settings(tmp_path / "missing.toml")


@pytest.mark.parametrize("name", shipped_configs())
def test_every_shipped_configuration_reads_by_name(name):
    settings = read_settings(name)
    assert settings.learner or settings.env
    settings.learner_config(algorithm="dqn")  # every value is a valid field
    settings.env_config(LEARNING_ENV)


def test_the_study_arm_is_the_studys_observation_reward_and_learners(tmp_path, monkeypatch):
    assert "study" in shipped_configs()
    study = read_settings("study")
    assert study.env_values() == {
        "observation": "study", "reward": "paper", "decision": "destination"
    }  # fmt: skip
    assert study.learner_values()["start_from_stay"] is False
    assert study.learner_values()["update_hours"] == HOURS_PER_WEEK  # one step a week
    # a file of the user's is never shadowed by a shipped name
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study").write_text("gamma = 0.6\n", "utf-8")
    assert read_settings("study").learner_values() == {"gamma": 0.6}


def test_settings_round_trip_through_toml(tmp_path):
    settings = read_settings(None, ["gamma=0.5", "hidden=[8, 8]", "env.reward=paper"])
    path = tmp_path / "best.toml"
    path.write_text(settings_toml(settings), "utf-8")
    assert read_settings(path) == settings


def test_train_takes_a_config_and_sets(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text("[learner]\nhidden = [8]\nlearning_starts = 10\n", "utf-8")
    out = tmp_path / "run"
    argv = ["train", "dqn", "--weeks", "1", "--out", str(out), "--quiet", "--config", str(path),
            "--set", "learner.validation_weeks=0"]  # fmt: skip
    assert main([*argv, "--set", "env.observation=study", "--set", "gamma=0.3"]) == 0
    config = (out / "config.json").read_text("utf-8")
    assert '"gamma": 0.3' in config and '"hidden": [\n      8\n    ]' in config
    assert '"observation": "study"' in config
    assert main([*argv, "--set", "gamma=7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--set gamma=7: learner.gamma: got 7.0" in err[0]


def test_an_experiment_refuses_settings_it_owns(capsys):
    assert main(["experiment", "exp2", "--out", "x", "--set", "learner.weeks=3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "learner.weeks" in err[0] and "--weeks" in err[0]
