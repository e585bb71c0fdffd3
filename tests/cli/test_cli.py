"""The savmarl command, run as a user runs it: in a subprocess, where a run needs a process of
its own; argument checks call `main` in this process (a subprocess pays the start-up)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.commands import in_process


def savmarl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "savmarl.cli", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "command",
    [(), ("simulate",), ("bench",), ("scenario",), ("scenario", "list"), ("scenario", "show")],
)
def test_every_command_has_help(command, capsys):
    assert in_process(*command, "--help") == 0
    assert "usage: savmarl" in capsys.readouterr().out


def test_the_console_script_exits_with_main_s_status():
    """The installed ``savmarl`` script itself: help exits 0, a bad argument 2 with one line."""
    script = Path(sys.executable).with_name("savmarl")
    assert script.is_file(), f"no console script beside {sys.executable}"
    helped = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=300)
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith("usage: savmarl") and helped.stderr == ""
    refused = subprocess.run(
        [script, "simulate", "--weeks", "0"], capture_output=True, text=True, timeout=300
    )
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr.count("\n") == 1 and "Traceback" not in refused.stderr
    assert refused.stderr.startswith("savmarl simulate: error: argument --weeks: expected")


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
def test_bad_arguments_give_one_clear_line(args, needle, capsys):
    assert in_process(*args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
