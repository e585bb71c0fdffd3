"""The savmarl command, run as a user runs it: in a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def savmarl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "savmarl.cli", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "command",
    [(), ("simulate",), ("bench",), ("scenario",), ("scenario", "list"), ("scenario", "show")],
)
def test_every_command_has_help(command):
    result = savmarl(*command, "--help")
    assert result.returncode == 0, result.stderr
    assert "usage: savmarl" in result.stdout


def test_simulate_json_reports_the_run():
    result = savmarl("simulate", "--policy", "random", "--weeks", "1", "--seed", "3", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["generated"] == report["served"] + report["abandoned"] + report["still_waiting"]
    assert report["generated"] > 150_000  # about 195,000 trips in an atlanta21 week
    assert len(report["weekly_reward"]) == 1
    assert report["weekly_reward"][0] == pytest.approx(report["paper_reward"])
    assert report["weekly_reward"][0] < 0
    assert report["total_cost"] == pytest.approx(
        report["wait_cost"] + report["empty_cost"] + report["parking_cost"]
    )
    assert report["relocations"] > 0
    again = savmarl("simulate", "--policy", "random", "--weeks", "1", "--seed", "3", "--json")
    assert json.loads(again.stdout) == report  # same seed, new process, same run


def test_simulate_prints_a_kpi_table():
    result = savmarl("simulate", "--policy", "stay")
    assert result.returncode == 0, result.stderr
    for label in ("requests generated", "served", "abandoned", "mean wait", "total cost"):
        assert label in result.stdout
    assert "relocations            0" in result.stdout


def test_bench_json_has_the_documented_keys():
    result = savmarl("bench", "--json")
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    for key in ("trips_per_s", "seconds_per_week", "peak_mb"):
        assert isinstance(figures[key], float) and figures[key] > 0
    assert {p["policy"] for p in figures["policies"]} == {"stay", "random"}


def test_scenario_list_and_show():
    listed = savmarl("scenario", "list")
    assert listed.returncode == 0 and "atlanta21" in listed.stdout
    shown = savmarl("scenario", "show", "atlanta21", "--json")
    summary = json.loads(shown.stdout)
    assert summary["zones"] == 21 and len(summary["zone_table"]) == 21
    assert summary["trips_per_day"]["Mon"] == pytest.approx(30_000)
    assert "Downtown" in savmarl("scenario", "show", "atlanta21").stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("simulate", "--weeks", "0"), "--weeks"),
        (("simulate", "--weeks", "two"), "--weeks"),
        (("simulate", "--seed", "-1"), "--seed"),
        (("simulate", "--policy", "greedy"), "--policy"),
        (("simulate", "--scenario", "paris"), "--scenario"),
        (("simulate", "--k", "99"), "k: got 99"),
        (("simulate", "--actions", "some"), "--actions"),
        (("frobnicate",), "invalid choice"),
        ((), "required"),
    ],
)
def test_bad_arguments_give_one_clear_line(args, needle):
    result = savmarl(*args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert needle in lines[0]
