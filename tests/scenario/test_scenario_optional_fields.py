"""The scenario format's optional fields: fares, empty-leg times, the source protocol's scalars
and the neighbour graph. A folder without them reads and saves exactly as before; with them,
the round trip is exact in both array forms; a bad value is one error naming file, field and
row."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from savmarl.errors import ConfigError, ScenarioError
from savmarl.scenario import get_builtin, read_scenario, save_scenario
from savmarl.scenario.folder import read_neighbours

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
NEW_FILES = {"fares.csv", "empty_travel_time.csv", "neighbours.csv"}
NEW_KEYS = ("vehicle_cost_per_min", "start_hour", "reference_step_minutes")


def with_everything():
    """tiny3 with fares, empty-leg times and the three scalars set."""
    base = read_scenario(TINY3)
    fares = np.zeros((24, 3, 3))
    fares[:, 0, 1] = 7.5
    fares[8, 2, 1] = 12.25
    empty = np.array(base.travel_time_min) * 0.75
    empty[3, 1, 2] = 2.5
    return base.replace(
        fare_per_trip=fares, empty_travel_time_min=empty, vehicle_cost_per_min=0.4,
        start_hour=19, reference_step_minutes=4,
    )  # fmt: skip


def test_a_folder_without_them_reads_and_saves_as_before(tmp_path):
    tiny = read_scenario(TINY3)
    assert tiny.fare_per_trip is None and tiny.empty_travel_time_min is None
    assert (tiny.vehicle_cost_per_min, tiny.start_hour, tiny.reference_step_minutes) == (0, 0, 60)
    for arrays in ("npz", "csv"):
        out = save_scenario(tiny, tmp_path / arrays, arrays=arrays)
        assert not NEW_FILES & {p.name for p in out.iterdir()}
        manifest = (out / "scenario.toml").read_text()
        assert not any(key in manifest for key in NEW_KEYS)
        assert read_scenario(out) == tiny
    out = save_scenario(get_builtin("atlanta21"), tmp_path / "a21")
    with zipfile.ZipFile(out / "arrays.npz") as archive:
        assert sorted(archive.namelist()) == [
            "demand_per_hour.npy", "distance_km.npy", "travel_time_min.npy",
        ]  # fmt: skip


@pytest.mark.parametrize("arrays", ["npz", "csv"])
def test_with_them_the_round_trip_is_exact(tmp_path, arrays):
    scenario = with_everything()
    out = save_scenario(scenario, tmp_path / "x", arrays=arrays, neighbours=[(0, 1), (1, 0)])
    back = read_scenario(out)
    assert back == scenario and back.content_digest() == scenario.content_digest()
    assert back.content_digest() != read_scenario(TINY3).content_digest()
    assert read_neighbours(out) == ((0, 1), (1, 0))
    if arrays == "csv":
        assert {"fares.csv", "empty_travel_time.csv"} <= {p.name for p in out.iterdir()}
    manifest = (out / "scenario.toml").read_text()
    assert "start_hour = 19" in manifest and "reference_step_minutes = 4" in manifest


def test_neighbours_are_none_where_the_folder_has_no_file():
    assert read_neighbours(TINY3) == ()


@pytest.fixture
def folder(tmp_path) -> Path:
    """tiny3 with everything, in CSV form."""
    return save_scenario(with_everything(), tmp_path / "x", arrays="csv", neighbours=[(0, 1)])


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, text[:400])
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("file", "old", "new", "needle"),
    [
        ("fares.csv", "7.5", "-7.5", "fares.csv: field 'dollars' at row 2"),
        ("fares.csv", "12.25", "2e6", "fares.csv: field 'dollars' at row"),
        ("fares.csv", "12.25", "nan", "fares.csv: field 'dollars'"),
        ("fares.csv", "dollars", "usd", "fares.csv"),
        ("empty_travel_time.csv", "2.5", "0.0", "empty_travel_time.csv: field 'minutes' at row"),
        ("scenario.toml", "start_hour = 19", "start_hour = 168", "field 'start_hour'"),
        ("scenario.toml", "start_hour = 19", "start_hour = 1.5", "field 'start_hour'"),
        ("scenario.toml", "reference_step_minutes = 4", "reference_step_minutes = 7",
         "field 'reference_step_minutes'"),
        ("scenario.toml", "vehicle_cost_per_min = 0.4", "vehicle_cost_per_min = -1.0",
         "field 'vehicle_cost_per_min'"),
        ("scenario.toml", "vehicle_cost_per_min = 0.4", "vehicle_cost_per_min = 2e6",
         "field 'vehicle_cost_per_min'"),
        ("neighbours.csv", "\n1,2", "\n1,9", "neighbours.csv: field 'destination_id' at row 2"),
        ("neighbours.csv", "\n1,2", "\n1,2\n1,2",
         "neighbours.csv: field 'destination_id' at row 3"),
    ],
)  # fmt: skip
def test_a_bad_value_is_one_error_naming_file_field_and_row(folder, file, old, new, needle):
    _edit(folder / file, old, new)
    with pytest.raises(ScenarioError) as error:
        read_scenario(folder)
    assert needle in str(error.value)
    if file == "scenario.toml":
        assert "scenario.toml" in str(error.value)


def test_an_empty_time_missing_for_a_pair_is_refused(folder):
    path = folder / "empty_travel_time.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(line for line in lines if not line.startswith("*,1,1,")))
    with pytest.raises(ScenarioError, match="empty_travel_time.csv.*no row for hour 0 from zone 1"):
        read_scenario(folder)


def test_a_fares_file_beside_npz_arrays_is_refused(tmp_path):
    out = save_scenario(with_everything(), tmp_path / "x")
    (out / "fares.csv").write_text("hour_of_day,origin_id,destination_id,dollars\n")
    with pytest.raises(ScenarioError, match="fares.csv beside a manifest"):
        read_scenario(out)


def test_an_optional_npz_array_of_the_wrong_shape_is_refused_from_its_header(tmp_path):
    out = save_scenario(with_everything(), tmp_path / "x")
    with np.load(out / "arrays.npz") as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["fare_per_trip"] = np.zeros((24, 2, 2))
    np.savez(out / "arrays.npz", **arrays)
    with pytest.raises(ScenarioError, match="fare_per_trip.*shape"):
        read_scenario(out)


def test_bad_neighbours_are_refused_before_writing(tmp_path):
    for bad in ([(0, 3)], [(0,)], [("a", 1)], [(0.5, 1)]):
        with pytest.raises(ConfigError, match="neighbours"):
            save_scenario(read_scenario(TINY3), tmp_path / "x", neighbours=bad)
    assert not (tmp_path / "x").exists()


def test_a_saved_folder_with_neighbours_can_be_saved_over(tmp_path):
    out = save_scenario(with_everything(), tmp_path / "x", neighbours=[(0, 1)])
    save_scenario(read_scenario(out), out)  # neighbours.csv is a scenario file: replaceable
    assert read_neighbours(out) == ()
    shutil.rmtree(out)
