"""``savmarl experiment rl4amod``: RL4AMOD's cities under its protocol, against the oracle."""

from __future__ import annotations

import json

import pytest

from savmarl.experiments.rl4amod import Args, protocol_config, shares
from savmarl.scenario import get_builtin
from tests.commands import in_process, one_line_error

CITY = "san_francisco"


@pytest.fixture(scope="module")
def benchmark(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl4amod")
    code = in_process(
        "experiment", "rl4amod", "--out", out, "--cities", CITY, "--seeds", 2,
        "--policies", "stay,equal_distribution,flow_oracle", "--no-progress",
    )  # fmt: skip
    assert code == 0
    return out


def test_each_city_is_read_against_its_reference(benchmark):
    summary = json.loads((benchmark / "summary.json").read_text())
    for matching in ("zone", "radius"):
        cell = summary[CITY][matching]
        assert cell["reference"] == "flow_oracle"
        assert cell["share_pct"]["flow_oracle"]["mean"] == pytest.approx(100.0)
        assert 0 < cell["share_pct"]["stay"]["mean"] < 150
    rows = json.loads((benchmark / "results.json").read_text())["rows"]
    assert len(rows) == 2 * 3 * 2  # matchings x policies x seeds
    # every policy met the same clients: revenue differs, the seeds are the same
    assert {r["seed"] for r in rows} == {0, 1}
    report = (benchmark / "report.md").read_text()
    assert "## zone matching" in report and "| san_francisco | flow_oracle |" in report
    assert "| 65 | 92 |" in report  # RL4AMOD's own figures for San Francisco beside ours


def test_the_protocol_sets_the_city_dynamics_and_the_matching_is_swapped():
    scenario = get_builtin(CITY)
    zone, radius = protocol_config(scenario, "zone"), protocol_config(scenario, "radius")
    assert (zone.matching, radius.matching) == ("zone", "radius")
    assert zone.step_minutes == scenario.reference_step_minutes == 3
    assert (zone.episode_steps, zone.patience, zone.reward) == (20, "step", "profit")


def test_a_rerun_keeps_the_cities_played_and_a_changed_one_is_played_again(benchmark):
    kept = benchmark / "cities" / f"{CITY}.json"
    before = kept.read_bytes()
    stamp = kept.stat().st_mtime_ns
    args = ["experiment", "rl4amod", "--out", benchmark, "--cities", CITY, "--no-progress",
            "--policies", "stay,equal_distribution,flow_oracle"]  # fmt: skip
    assert in_process(*args, "--seeds", 2) == 0
    assert kept.stat().st_mtime_ns == stamp  # kept, not played again
    assert in_process(*args, "--seeds", 1) == 0
    assert kept.read_bytes() != before  # another seed range: played again
    assert len(json.loads(kept.read_text())["rows"]) == 2 * 3


def test_shares_are_paired_by_seed():
    rows = [
        {"policy": "stay", "seed": 0, "profit": 50.0},
        {"policy": "stay", "seed": 1, "profit": 90.0},
        {"policy": "flow_oracle", "seed": 0, "profit": 100.0},
        {"policy": "flow_oracle", "seed": 1, "profit": 50.0},
    ]
    out = shares(rows, ("stay", "flow_oracle"))
    # seed by seed, 50% and 180%; the ratio of the means would be 70 / 75
    assert out["share_pct"]["stay"]["mean"] == pytest.approx(115.0)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"policies": ("stay", "equal_distribution")}, "policies"),
        ({"cities": ("atlanta21",)}, "cities"),
        ({"seeds": 0}, "seeds"),
        ({"matchings": ("nearest",)}, "matchings"),
    ],
)
def test_bad_options_are_refused_by_name(options, field):
    with pytest.raises(Exception, match=field):
        Args(out="x", **options)


def test_a_bad_option_at_the_command_is_one_line(tmp_path, capsys):
    assert in_process("experiment", "rl4amod", "--out", tmp_path, "--policies", "stay") == 2
    assert "policies" in one_line_error(capsys, "experiment")
