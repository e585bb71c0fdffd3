"""The experiments' learner runs choose their checkpoint on 5 validation weeks by default, and
a run that asks for none (``--set learner.validation_weeks=0``) is the run made before, id and
all."""

from __future__ import annotations

from pathlib import Path

import pytest

from savmarl.errors import ConfigError
from savmarl.experiments import decentral, exp1, exp2
from savmarl.experiments.runs import RunSpec

TINY3 = str(Path(__file__).resolve().parents[2] / "examples" / "tiny3")
EXPERIMENTS = {"exp1": exp1, "exp2": exp2, "decentral": decentral}


def training_specs(module, **options) -> list[RunSpec]:
    args = module.Args(out="unused", scenario=TINY3, seeds=2, weeks=2, **options)
    return [arm.spec for arm in module.build_arms(args) if arm.spec.kind == "train"]


def before_validation(spec: RunSpec) -> RunSpec:
    """``spec`` as the experiments planned it before they chose on validation weeks: its
    learner settings without any validation_weeks."""
    kept = tuple((k, v) for k, v in spec.learner if k != "validation_weeks")
    return RunSpec(
        "train", spec.method, sharing=spec.sharing, env=spec.env, seed=spec.seed,
        weeks=spec.weeks, scenario=spec.scenario, learner=kept,
    )  # fmt: skip


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_the_experiments_learners_choose_on_five_validation_weeks(name):
    specs = training_specs(EXPERIMENTS[name])
    assert specs
    for spec in specs:
        assert spec.learner_config().validation_weeks == 5
        # a new run: it is not the one the same command planned before
        assert spec.run_id != before_validation(spec).run_id


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_no_validation_weeks_keeps_the_run_ids_of_before(name):
    specs = training_specs(EXPERIMENTS[name], set=("learner.validation_weeks=0",))
    assert specs
    for spec in specs:
        assert spec.learner_config().validation_weeks == 0
        assert spec.run_id == before_validation(spec).run_id
        assert "learner.validation_weeks" not in spec.as_dict()


def test_other_validation_weeks_and_settings_are_kept():
    specs = training_specs(exp2, set=("learner.validation_weeks=2", "learner.gamma=0.5"))
    for spec in specs:
        assert dict(spec.learner) == {"validation_weeks": 2, "gamma": 0.5}


def test_exp2_trains_each_learner_as_shared_zone_agents_too_where_asked():
    assert {spec.sharing for spec in training_specs(exp2)} == {"centralised"}  # the study's
    args = exp2.Args(out="unused", scenario=TINY3, seeds=2, weeks=2,
                     sharing=("centralised", "shared"))  # fmt: skip
    trained = [arm for arm in exp2.build_arms(args) if arm.spec.kind == "train"]
    pairs = {(arm.spec.method, arm.spec.sharing): arm.label for arm in trained}
    for algorithm, name in (("dqn", "DQN"), ("ddqn", "DDQN"), ("reinforce", "REINFORCE")):
        assert pairs[algorithm, "centralised"] == name  # the study's labels stay
        assert pairs[algorithm, "shared"] == f"{name}, shared zone agents"
    assert len(trained) == 3 * 2 * 2  # 3 learners x 2 variants x 2 seeds
    with pytest.raises(ConfigError, match="sharing"):
        exp2.Args(out="unused", scenario=TINY3, sharing=("everyone",))


def test_decentral_compares_the_studys_three_learners_by_default():
    specs = training_specs(decentral)
    assert {(s.method, s.sharing) for s in specs} == {
        (a, v) for a in ("dqn", "ddqn", "reinforce")
        for v in ("centralised", "shared", "independent")
    }  # fmt: skip
