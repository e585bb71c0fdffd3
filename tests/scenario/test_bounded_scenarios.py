"""Scenario values read strictly and capped: numbers with underscores, values that
would make a cost infinite, fleets beyond the memory budget, zone tables that are too long or
gzip bombs, import options that overflow, and a hard link whose content must not be echoed."""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.commands import in_process, one_line_error

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
TRIPS = (
    "VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,trip_distance,"
    "PULocationID,DOLocationID\n1,2018-01-01 08:10:00,2018-01-01 08:22:00,1,1.5,1,2\n"
)


@pytest.fixture()
def city(tmp_path) -> Path:
    return Path(shutil.copytree(TINY3, tmp_path / "tiny3"))


def _replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    "file, old, new",
    [
        ("distance.csv", "1, 1, 1.0", "1, 1, 1e308"),
        ("scenario.toml", "energy_cost_per_km = 0.09", "energy_cost_per_km = 1e308"),
        ("zones.csv", "1.00,", "1e308,"),
        ("scenario.toml", 'distribution = "fixed"\nmedian = 15.0\nsigma = 0.0',
         'distribution = "lognormal"\nmedian = 15.0\nsigma = 1e308'),
    ],
)  # fmt: skip
def test_a_value_near_1e308_is_refused_not_reported_as_infinity(file, old, new, city, capsys):
    _replace(city / file, old, new)
    assert in_process("simulate", "--scenario", city, "--weeks", "1", "--json") == 2
    assert "at most" in one_line_error(capsys, "simulate")


def test_a_demand_cell_with_an_underscore_is_refused(city, capsys):
    demand = city / "demand.csv"
    lines = demand.read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if line and line[0].isdigit() or "*" in line[:3])
    cells = lines[row].rsplit(",", 1)
    lines[row] = f"{cells[0]}, 0_5"
    demand.write_text("\n".join(lines) + "\n")
    assert in_process("scenario", "validate", city) == 2
    assert "0_5" in one_line_error(capsys, "scenario")


@pytest.mark.parametrize("cell", ["0x10", "inf", "nan", "1_000"])
def test_a_distance_cell_that_is_no_decimal_number_is_refused(cell, city, capsys):
    _replace(city / "distance.csv", "1, 1, 1.0", f"1, 1, {cell}")
    assert in_process("scenario", "validate", city) == 2
    assert "decimal number" in one_line_error(capsys, "scenario")


def test_a_fleet_beyond_the_memory_budget_is_refused(city, capsys):
    _replace(city / "scenario.toml", "fleet_size = 6", "fleet_size = 100000000")
    _replace(city / "zones.csv", "4,              1.00,                 2",
             "400000000, 1.00, 99999996")  # fmt: skip
    assert in_process("scenario", "validate", city) == 2
    assert "memory" in one_line_error(capsys, "scenario")


def test_a_hard_link_to_a_foreign_file_is_not_echoed(city, tmp_path, capsys):
    foreign = tmp_path / "secret.txt"
    foreign.write_text("root:x:0:0:root:/root:/bin/bash\n")
    (city / "zones.csv").unlink()
    os.link(foreign, city / "zones.csv")
    assert in_process("scenario", "validate", city) == 2
    assert "root:x" not in one_line_error(capsys, "scenario")


def _import_files(tmp_path: Path, zones: str) -> list[object]:
    (tmp_path / "t.csv").write_text(TRIPS)
    (tmp_path / "z.csv").write_text(zones)
    return ["scenario", "import", "--trips", tmp_path / "t.csv", "--zones", tmp_path / "z.csv",
            "--out", tmp_path / "out"]  # fmt: skip


@pytest.mark.parametrize(
    "option", ["fleet_size = 100000000000000000000", "fleet_per_peak_vehicle_hour = 1e300"]
)
def test_an_import_option_that_would_overflow_is_one_line(option, tmp_path, capsys):
    args = _import_files(tmp_path, "id,name,x_km,y_km\n1,A,0,0\n2,B,0,2\n")
    (tmp_path / "c.toml").write_text(option + "\n")
    assert in_process(*args, "--config", tmp_path / "c.toml") == 2
    assert option.split()[0] in one_line_error(capsys, "scenario")


LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3_000_000_000, 3_000_000_000))
from savmarl.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_an_import_of_1500_zones_is_refused_before_allocating(tmp_path):
    rows = "".join(f"{i},Z{i},{i},0\n" for i in range(1, 1501))
    args = _import_files(tmp_path, "id,name,x_km,y_km\n" + rows)
    # under an address-space limit: allocating first takes 4.7 GB
    result = subprocess.run(
        [sys.executable, "-c", LIMITED, *map(str, args)], capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "at most 500" in result.stderr


def test_a_gzip_bomb_zone_table_is_refused_as_it_expands(tmp_path, capsys):
    args = _import_files(tmp_path, "")
    bomb = tmp_path / "z.csv.gz"
    with gzip.open(bomb, "wb", compresslevel=9) as handle:
        handle.write(b"id,name,x_km,y_km\n1,A,0,0\n")
        block = b"#" + b" " * (2**20 - 2) + b"\n"
        for _ in range(40):  # 40 MB of comment, over the 16 MiB cap, from a 40 KB file
            handle.write(block)
    args[args.index(tmp_path / "z.csv")] = bomb
    assert in_process(*args) == 2
    assert "bytes" in one_line_error(capsys, "scenario")


def test_a_trip_file_with_one_huge_line_is_refused_as_it_is_read(tmp_path, capsys):
    args = _import_files(tmp_path, "id,name,x_km,y_km\n1,A,0,0\n2,B,0,2\n")
    trips = tmp_path / "t.csv.gz"
    with gzip.open(trips, "wb", compresslevel=1) as handle:
        handle.write(TRIPS.encode())
        handle.write(b"1,2018-01-01 08:10:00,")
        for _ in range(40):  # one 40 MB line, over the 16 MiB cap
            handle.write(b"9" * 2**20)
        handle.write(b"\n")
    args[args.index(tmp_path / "t.csv")] = trips
    assert in_process(*args) == 2
    assert "at most" in one_line_error(capsys, "scenario")
