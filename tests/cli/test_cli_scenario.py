"""``savmarl scenario validate | import | show | plot``, run as a user runs them."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from savmarl.cli import main

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


def savmarl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "savmarl.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def one_error_line(capsys, *args: str) -> str:
    """The error of ``main(args)`` run in this process: exit status 2, one line on stderr."""
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    assert status == 2, captured.out + captured.err
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    return lines[0]


# Each subprocess pays the command's start-up, so the checks that need a real process run in
# one each, and the rest call `main` in this process.
def test_validate_accepts_the_example_and_rejects_a_broken_copy(tmp_path, capsys):
    assert main(["scenario", "validate", str(TINY3)]) == 0
    out = capsys.readouterr().out
    assert "valid" in out and "tiny3: 3 zones, 6 SAVs" in out
    broken = Path(shutil.copytree(TINY3, tmp_path / "broken"))
    (broken / "demand.csv").write_text(
        (broken / "demand.csv").read_text().replace("*, 1, 3, 0.25", "*, 1, 42, 0.25")
    )
    line = one_error_line(capsys, "scenario", "validate", broken)
    assert str(broken / "demand.csv") in line
    assert "field 'destination_id' at row 9: got 42" in line


def test_import_then_show_the_result(tmp_path, capsys):
    zones = tmp_path / "zones.csv"
    zones.write_text("id,name,lat,lon\n10,Harbour,40.70,-74.01\n11,Hill,40.72,-73.99\n")
    trips = tmp_path / "trips.csv"
    trips.write_text(
        "departure_time,origin_zone,destination_zone,duration_min\n"
        + "".join(f"2024-05-0{d} 0{h}:30:00,10,11,12\n" for d in (6, 7) for h in range(10))
        + "2024-05-06 09:00:00,10,99,12\n"
    )
    out = tmp_path / "city"
    result = savmarl(
        "scenario", "import", "--trips", trips, "--zones", zones, "--out", out,
        "--schema", "generic", "--fleet-size", "4", "--parking-fee", "1.5",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "unknown_zone" in result.stdout and "Mon 1  Tue 1" in result.stdout
    assert (out / "scenario.toml").is_file()
    shown = savmarl("scenario", "show", out, "--json")
    summary = json.loads(shown.stdout)
    assert summary["fleet_size"] == 4 and summary["zones"] == 2
    assert summary["trips_per_day"]["Mon"] == pytest.approx(10)
    assert summary["parking_fee_per_hour"] == {"min": 1.5, "max": 1.5}
    code = main(
        ["scenario", "import", "--trips", str(trips), "--zones", str(zones), "--out",
         str(tmp_path / "s"), "--schema", "generic", "--strict"]
    )  # fmt: skip
    assert code == 2
    line = capsys.readouterr().err.strip()
    assert "row 22" in line and "unknown_zone" in line and "\n" not in line
    assert not (tmp_path / "s").exists()


def test_plot_writes_a_png(tmp_path):
    out = tmp_path / "map.png"
    result = savmarl("scenario", "plot", "manhattan61", "--out", out)
    assert result.returncode == 0, result.stderr
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width > 400 and height > 400
    assert len(data) > 20_000
    from matplotlib.image import imread

    pixels = imread(out)
    assert pixels.shape[:2] == (height, width) and pixels.std() > 0.05  # not a blank image


def test_show_and_simulate_take_a_path(capsys):
    assert main(["scenario", "show", str(TINY3)]) == 0
    assert "tiny3: 3 zones" in capsys.readouterr().out
    assert main(["simulate", "--scenario", str(TINY3), "--k", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scenario"] == "tiny3" and report["generated"] > 300


def test_plot_without_polygons_and_the_list(tmp_path, capsys):
    assert main(["scenario", "plot", str(TINY3), "--out", str(tmp_path / "t.png")]) == 0
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["scenario", "list"]) == 0
    listed = capsys.readouterr().out
    assert "manhattan61" in listed and "atlanta21" in listed


@pytest.mark.parametrize("command", ["validate", "import", "plot", "show"])
def test_new_commands_have_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["scenario", command, "--help"])
    assert exit_.value.code == 0
    assert f"usage: savmarl scenario {command}" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["scenario", "show", "paris"], "NAME_OR_PATH"),
        (["scenario", "validate", "no/such/folder"], "PATH"),
        (["bench", "--scenario", "paris"], "--scenario"),
        (["scenario", "import", "--trips", "t.csv", "--zones", "z.csv"], "--out"),
        ("scenario import --trips t --zones z --out o --fleet-size 0".split(), "--fleet-size"),
        (["scenario", "plot", "atlanta21"], "--out"),
    ],
)
def test_bad_arguments_give_one_line(args, needle, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]


def test_import_errors_are_one_line_in_process(tmp_path, capsys):
    code = main(
        ["scenario", "import", "--trips", str(tmp_path / "none.csv"), "--zones",
         str(TINY3 / "zones.csv"), "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "zones.csv" in err[0]  # tiny3's zones.csv is no import zone table


def test_headroom_reports_every_policy_against_stay(capsys):
    assert main(["scenario", "headroom", str(TINY3), "--seeds", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    policies = report["policies"]
    assert list(policies) == [
        "stay",
        "imbalance",
        "lp",
        "lp_surplus",
        "lp_parking",
        "mpc",
        "flow_mpc",
        "oracle",
        "flow_oracle",
        "bound",
    ]
    assert report["seed_list"] == [0, 1]
    stay = np.array(policies["stay"]["weekly_total_cost_per_seed"])
    bound = np.array(policies.pop("bound")["weekly_total_cost_per_seed"])
    for name, row in policies.items():
        assert (np.array(row["weekly_total_cost_per_seed"]) >= bound).all(), name
        saved = row["saving_share_of_stay"]
        cost = np.array(row["weekly_total_cost_per_seed"])
        assert saved["total"]["mean"] == pytest.approx(np.mean((stay - cost) / stay)), name
        parts = sum(saved[p]["mean"] for p in ("wait_cost", "empty_cost", "parking_cost"))
        hours = saved["peak_hours"]["mean"] + saved["offpeak_hours"]["mean"]
        assert parts == pytest.approx(saved["total"]["mean"], abs=1e-9), name
        assert hours == pytest.approx(saved["total"]["mean"], abs=1e-9), name
    assert policies["stay"]["weekly_relocations"]["mean"] == 0
    assert 0 < report["offpeak_intra_zone_floor_min"] <= report["offpeak_wait_min_stay"]["mean"]


def test_import_takes_a_glob_and_quiet(tmp_path, capsys):
    zones = tmp_path / "zones.csv"
    zones.write_text("id,name,x_km,y_km\n10,Harbour,0,0\n11,Hill,1,1\n")
    for day in (6, 13):  # two Mondays, one file each
        (tmp_path / f"2024-05-{day:02}.csv").write_text(
            "departure_time,origin_zone,destination_zone\n"
            + "".join(f"2024-05-{day:02} 0{h}:30:00,10,11\n" for h in range(4))
        )
    args = ["scenario", "import", "--trips", str(tmp_path / "2024-*.csv"), "--zones", str(zones),
            "--schema", "generic", "--quiet", "--json"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "city")]) == 0
    report = json.loads(capsys.readouterr().out)["report"]
    assert report["records"] == 8 and report["days_per_weekday"][0] == 2
    code = main([*args[:3], str(tmp_path / "2023-*.csv"), *args[4:], "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2023-*.csv" in err[0] and "matching" in err[0]


def test_bench_import_reports_records_per_second_and_memory(capsys):
    assert main(["bench", "--import", "--rows", "2000", "--formats", "parquet", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (timing,) = result["imports"]
    assert timing["format"] == "parquet" and timing["rows"] == 2000
    assert timing["used"] + timing["set_aside"] == 2000
    assert timing["records_per_s"] > 0 and timing["peak_mb"] > timing["baseline_mb"] > 0
