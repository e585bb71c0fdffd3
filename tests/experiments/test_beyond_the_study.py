"""PPO and VDN as arms of the exp2 and decentral experiments."""

from __future__ import annotations

import json

from savmarl.cli import main
from savmarl.scenario import save_scenario
from tests.policies.test_learners import one_way_city


def test_exp2_and_decentral_take_ppo_and_vdn(tmp_path):
    city = str(save_scenario(one_way_city(), tmp_path / "one_way"))
    runs = str(tmp_path / "runs")  # the two experiments share the learners' runs
    # one evaluation and one validation week: the arms' plumbing is as under the default 5 each
    common = ["--quick", "--weeks", "1", "--scenario", city, "--runs", runs, "--no-progress",
              "--set", "learner.eval_weeks=1", "--set", "learner.validation_weeks=1"]  # fmt: skip
    exp2 = tmp_path / "exp2"
    options = ["--algorithms", "ppo,vdn", "--baselines", "stay", "--k", "2", "--out", str(exp2)]
    assert main(["experiment", "exp2", *common, *options]) == 0
    table = json.loads((exp2 / "summary.json").read_text())["honest_table"]
    assert [row["method"] for row in table] == ["imbalance", "PPO", "VDN", "stay"]
    decentral = tmp_path / "decentral"
    options = [
        "--algorithms",
        "ppo,vdn",
        "--sharing",
        "shared",
        "--k",
        "2",
        "--out",
        str(decentral),
    ]
    assert main(["experiment", "decentral", *common, *options]) == 0
    table = json.loads((decentral / "summary.json").read_text())["table"]
    assert [(row["algorithm"], row["sharing"]) for row in table] == [
        ("ppo", "centralised"), ("ppo", "shared"), ("vdn", "centralised"), ("vdn", "shared"),
    ]  # fmt: skip
