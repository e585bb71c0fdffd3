"""Scenario folders are untrusted: sizes are checked before allocating, demand is bounded,
symlinked files are refused, and a scenario's content has one digest."""

from __future__ import annotations

import io
import shutil
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from savmarl.errors import ScenarioError
from savmarl.scenario import MAX_COUNT, Scenario, load_scenario, read_scenario, save_scenario
from savmarl.scenario.model import MAX_TRIPS_PER_HOUR, MAX_ZONES

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
ZONES_HEADER = "id,name,x_km,y_km,parking_spaces,parking_fee_per_hour,initial_vehicles\n"
PEAK_LIMIT = 128 * 2**20
"""Bytes a refused folder may allocate while being read: far below the arrays it declares."""


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    return Path(shutil.copytree(TINY3, tmp_path / "tiny3"))


def _many_zones(folder: Path, n: int) -> None:
    """``n`` zones with one vehicle each, one travel-time row and one demand row: a few bytes
    of arrays declaring (168, n, n) of demand."""
    rows = "".join(f"{i},z{i},{i}.0,0.0,1,0.0,1\n" for i in range(1, n + 1))
    (folder / "zones.csv").write_text(ZONES_HEADER + rows)
    (folder / "travel_time.csv").write_text(
        "hour_of_day,origin_id,destination_id,minutes\n*,1,1,2\n"
    )
    (folder / "demand.csv").write_text("hour_of_week,origin_id,destination_id,trips_per_hour\n")
    manifest = (folder / "scenario.toml").read_text()
    (folder / "scenario.toml").write_text(manifest.replace("fleet_size = 6", f"fleet_size = {n}"))


def _peak_while_refused(folder: Path, match: str) -> int:
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError, match=match):
            read_scenario(folder)
        peak = tracemalloc.get_traced_memory()[1]
        print(f"peak {peak / 2**20:.1f} MiB")
        return peak
    finally:
        tracemalloc.stop()


def test_a_folder_declaring_more_zones_than_the_limit_is_refused_before_allocating(tiny):
    _many_zones(tiny, MAX_ZONES + 1)
    peak = _peak_while_refused(tiny, rf"zones\.csv: field 'id' at row {MAX_ZONES + 2}.*at most")
    assert peak < PEAK_LIMIT


def test_missing_travel_times_are_found_before_demand_is_allocated(tiny):
    # MAX_ZONES zones and a tiny demand.csv: the demand array alone would be 336 MB
    _many_zones(tiny, MAX_ZONES)
    peak = _peak_while_refused(tiny, r"travel_time\.csv: field 'minutes'.*no row for hour 0")
    assert peak < PEAK_LIMIT


def test_a_scenario_of_too_many_zones_is_refused_in_memory_too():
    with pytest.raises(ScenarioError, match=rf"zone_ids.*at most {MAX_ZONES} zones"):
        Scenario(
            "big", tuple(range(MAX_ZONES + 1)), (), None, None, None, None, None, None, 1, None
        )


def _npz_declaring(path: Path, name: str, shape: tuple[int, ...]) -> None:
    """Rewrite one member of an npz archive as a header declaring ``shape`` and 16 bytes."""
    with zipfile.ZipFile(path) as archive:
        members = {info.filename: archive.read(info) for info in archive.infolist()}
    header = io.BytesIO()
    np.lib.format.write_array_header_2_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    members[f"{name}.npy"] = header.getvalue() + b"\0" * 16
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for member, data in members.items():
            archive.writestr(member, data)


@pytest.mark.parametrize(
    "name, shape",
    [("demand_per_hour", (168, 10**6, 10**6)), ("distance_km", (40_000, 40_000)),
     ("travel_time_min", (24, 3, 3, 10**9))],
)  # fmt: skip
def test_an_npz_header_declaring_a_huge_array_is_refused_unread(tmp_path, name, shape):
    folder = save_scenario(read_scenario(TINY3), tmp_path / "npz")
    _npz_declaring(folder / "arrays.npz", name, shape)
    peak = _peak_while_refused(folder, rf"arrays\.npz: field '{name}'.*shape \(")
    assert peak < PEAK_LIMIT


@pytest.mark.parametrize("rate", ["1e20", "1e300", "1000001"])
def test_a_demand_rate_beyond_the_limit_is_refused_naming_the_row(tiny, rate):
    demand = tiny / "demand.csv"
    demand.write_text(demand.read_text().replace("*, 1, 2, 0.5", f"*, 1, 2, {rate}"))
    line = next(i for i, text in enumerate(demand.read_text().splitlines(), 1) if rate in text)
    with pytest.raises(ScenarioError, match=rf"demand\.csv: field 'trips_per_hour' at row {line}"):
        load_scenario(tiny)


def test_a_city_wide_demand_beyond_the_limit_is_refused(tiny):
    each = MAX_TRIPS_PER_HOUR * 0.6  # within the limit for a pair, not for the city
    demand = tiny / "demand.csv"
    text = demand.read_text().replace("*, 1, 2, 0.5", f"*, 1, 2, {each}")
    demand.write_text(text.replace("*, 2, 1, 0.5", f"*, 2, 1, {each}"))
    city_wide = r"demand\.csv: field 'trips_per_hour'.*in the whole city"
    with pytest.raises(ScenarioError, match=city_wide):
        load_scenario(tiny)


def test_counts_beyond_the_limit_are_refused(tiny):
    zones = tiny / "zones.csv"
    zones.write_text(
        zones.read_text().replace("1,  North,  0.0,   2.0, 4,", "1,  North,  0.0,   2.0, 1e20,")
    )
    with pytest.raises(ScenarioError, match=rf"parking_spaces.*at most {MAX_COUNT}"):
        load_scenario(tiny)


@pytest.mark.parametrize("name", ["zones.csv", "demand.csv", "scenario.toml", "travel_time.csv"])
def test_a_symlinked_file_is_refused_without_echoing_it(tiny, tmp_path, name):
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-TOKEN-1234,hunter2\nmore\n")
    (tiny / name).unlink()
    (tiny / name).symlink_to(secret)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(tiny)
    assert "symbolic link" in str(caught.value) and name in str(caught.value)
    assert "SECRET" not in str(caught.value) and "hunter2" not in str(caught.value)


def test_the_content_digest_follows_the_content_not_the_form_or_the_path(tiny, tmp_path):
    scenario = load_scenario(tiny)
    npz = save_scenario(scenario, tmp_path / "elsewhere" / "as-npz")
    assert load_scenario(npz).content_digest() == scenario.content_digest()
    assert scenario.replace(description="other words").content_digest() == scenario.content_digest()
    busier = scenario.replace(demand_per_hour=scenario.demand_per_hour * 3)
    assert busier.content_digest() != scenario.content_digest()
    assert scenario.with_fleet(5).content_digest() != scenario.content_digest()
