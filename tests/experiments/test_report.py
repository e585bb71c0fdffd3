"""The report builder, on results made by hand: what an experiment declares is what it gets."""

from __future__ import annotations

import dataclasses
import json

import pytest

from savmarl.experiments.report import (
    BEST_BASELINE,
    MEAN_OVER_SEEDS,
    STUDY_PROTOCOL,
    Comparison,
    ReportSpec,
    Table,
    best,
    best_gain,
    gain,
    mean,
    write_report,
)
from savmarl.experiments.results import ResultRow, Results
from savmarl.experiments.stats import estimate, improvement

REWARDS = {"ref": [[-100.0, -90.0], [-110.0, -100.0]], "new": [[-95.0, -80.0], [-99.0, -90.0]]}
"""Per arm, per seed, the weekly rewards of two weeks."""


def _results() -> Results:
    zero = {f.name: 0 for f in dataclasses.fields(ResultRow) if f.type in ("int", "float")}
    rows = [
        ResultRow(**{**zero, "experiment": "demo", "scenario": "city", "arm": arm,
                     "run_id": f"{arm}-{seed}", "kind": "baseline" if arm == "ref" else "train",
                     "method": arm, "sharing": "centralised", "actions": "nearest", "k": 4,
                     "seed": seed, "week": week + 1, "reward": reward, "requests": 10})
        for arm, seeds in REWARDS.items()
        for seed, weeks in enumerate(seeds)
        for week, reward in enumerate(weeks)
    ]  # fmt: skip
    return Results(rows)


def _spec() -> ReportSpec:
    return ReportSpec(
        experiment="demo",
        title="demo on {scenario}",
        comparisons=[Comparison(arm, "ref", (arm.upper(),), {"method": arm}) for arm in REWARDS],
        tables=[
            Table(
                "study",
                STUDY_PROTOCOL,
                ("method",),
                (
                    best("week {week}", "reward"),
                    best_gain("gain (%)", "gain_pct"),
                ),
            ),
            Table(
                "honest",
                MEAN_OVER_SEEDS,
                ("method",),
                (
                    mean("ref, week {week}", "ref", side="against"),
                    mean("last {tail}", "reward_last_{tail}", tail=True),
                    gain("gain, last {tail} (%)", "gain_pct_last_{tail}", tail=True),
                ),
                note="A note.",
            ),
        ],  # fmt: skip
        panels={"all": list(REWARDS)},
        headline=(BEST_BASELINE,),
        intro="The training weeks.",
        improvement_over="ref",
        seeds=2,
        weeks=2,
        tail=2,
        best_seeds=2,
        budget={"k": 4},
    )


def test_the_builder_writes_what_the_experiment_declares(tmp_path):
    report = write_report(_spec(), _results(), tmp_path).read_text()
    assert report.startswith("# demo on city\n\n2 seeds x 2 training weeks per run.\n")
    assert "No evaluation was recorded" in report  # no evaluation.csv
    assert "### Training week 2, the study's protocol (best of seeds 0 and 1)\n" in report
    assert (
        "### Training week 2 and the last 2 weeks, mean ± 95% interval over 2 seeds\n\n" in report
    )
    assert "A note.\n\n| method | ref, week 2 | last 2 | gain, last 2 (%) |" in report
    # the reference's own row leaves its improvements blank
    assert "| REF | -90.0 |  |" in report and "| NEW | -80.0 | +11.11 |" in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["budget"] == {"weeks": 2, "seeds": 2, "k": 4, "tail_weeks": 2}
    assert summary["improvement"].startswith("(a - b) / |b| * 100 of the weekly reward, b = ref")
    new = summary["study"][1]
    assert new == {"method": "new", "reward": -80.0, "gain_pct": improvement(-80.0, -90.0)}
    assert summary["study"][0]["gain_pct"] == 0.0  # in the JSON all the same
    honest = summary["honest"][1]
    assert list(honest) == ["method", "ref", "reward_last_2", "gain_pct_last_2"]
    assert honest["ref"] == estimate([-90.0, -100.0]).as_dict()  # the arm it is against
    paired = [improvement(-87.5, -95.0), improvement(-94.5, -105.0)]
    assert honest["gain_pct_last_2"]["mean"] == pytest.approx(sum(paired) / 2)
    for name in ("learning_curves.png", "component_costs.png"):
        assert (tmp_path / name).read_bytes().startswith(b"\x89PNG")
