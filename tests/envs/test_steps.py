"""Steps of any length, episodes of any length, zone matching, one-step patience, profit and
the protocol presets, at the env layer."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from savmarl import ConfigError
from savmarl.envs.core import LISTED_WHERE_SET, STEP_MINUTES, EnvConfig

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
