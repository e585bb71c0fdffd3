"""Scenario files: exact round trips, the worked example, and malformed files rejected with
one `ScenarioError` naming the file, the field, the row and the value."""

from __future__ import annotations

import io
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import savmarl
from savmarl.errors import ConfigError, ScenarioError
from savmarl.scenario import (
    Scenario,
    get_builtin,
    load_scenario,
    read_polygons,
    read_scenario,
    save_scenario,
)

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    """A copy of the hand-written CSV example."""
    return Path(shutil.copytree(TINY3, tmp_path / "tiny3"))


@pytest.fixture
def tiny_npz(tmp_path: Path) -> Path:
    """The example saved in npz form, with a polygon file."""
    scenario = read_scenario(TINY3)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    polygons = {1: [square + [0, 2]], 2: [square], 3: [square - [0, 2]]}
    return save_scenario(scenario, tmp_path / "tiny3npz", polygons=polygons)


# ================================================================================== the example
def test_a_file_older_than_the_pickup_radius_loads_with_inf_and_says_so_once(tmp_path):
    folder = tmp_path / "old"
    shutil.copytree(TINY3, folder)
    manifest = folder / "scenario.toml"
    lines = manifest.read_text().splitlines(keepends=True)
    manifest.write_text("".join(line for line in lines if not line.startswith("max_pickup_min")))
    with pytest.warns(UserWarning, match="no max_pickup_min") as said:
        assert load_scenario(folder).max_pickup_min == float("inf")
    assert len(said) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second read says nothing more
        load_scenario(folder)


def test_worked_example_loads_as_documented():
    scenario = load_scenario(str(TINY3))
    assert scenario.name == "tiny3"
    assert scenario.max_pickup_min == 15.0
    assert scenario.zone_ids == (1, 2, 3)
    assert scenario.zone_names == ("North", "Centre", "South")
    assert scenario.fleet_size == 6
    assert scenario.initial_vehicles.tolist() == [2, 2, 2]
    assert scenario.parking_spaces.tolist() == [4, 3, 3]
    # '*' rows fill every hour; the Monday 08:00 rows override them; omitted pairs are 0
    assert scenario.demand_per_hour[0, 0, 1] == 0.5
    assert scenario.demand_per_hour[8, 0, 1] == 3.0
    assert scenario.demand_per_hour[8 + 24, 0, 1] == 0.5  # Tuesday 08:00 is not overridden
    assert scenario.demand_per_hour[:, 0, 0].sum() == 0.0
    assert scenario.travel_time_min[8, 0, 1] == 9.0
    assert scenario.travel_time_min[9, 0, 1] == 6.0
    assert scenario.distance_km[0, 2] == 5.0
    assert scenario.trips_per_day()[0] == pytest.approx(24 * 2.5 + 2.5 + 1.5)
    assert scenario.value_of_time.distribution == "fixed"


def test_manifest_path_and_folder_path_give_the_same_scenario():
    assert load_scenario(TINY3 / "scenario.toml") == load_scenario(TINY3)


def test_load_scenario_is_exported_and_takes_built_in_names():
    assert savmarl.load_scenario("atlanta21") is get_builtin("atlanta21")
    with pytest.raises(ScenarioError, match="built-in scenario"):
        savmarl.load_scenario("no-such-scenario")


# ================================================================================== round trips
@pytest.mark.parametrize("arrays", ["npz", "csv"])
@pytest.mark.parametrize("name", ["atlanta21", "tiny3"])
def test_round_trip_is_exact(tmp_path, name, arrays):
    original = get_builtin(name) if name != "tiny3" else read_scenario(TINY3)
    path = save_scenario(original, tmp_path / name, arrays=arrays)
    loaded = load_scenario(path)
    assert loaded == original
    again = save_scenario(loaded, tmp_path / f"{name}-again", arrays=arrays)
    for file in path.iterdir():  # the same scenario gives the same bytes
        assert file.read_bytes() == (again / file.name).read_bytes(), file.name


def test_manhattan61_round_trip_npz(tmp_path):
    original = get_builtin("manhattan61")
    loaded = load_scenario(save_scenario(original, tmp_path / "m"))
    assert loaded == original
    with np.load(tmp_path / "m" / "arrays.npz") as archive:  # float32-exact arrays stay float32
        assert archive["demand_per_hour"].dtype == np.float32


@pytest.mark.slow
def test_manhattan61_round_trip_csv(tmp_path):
    original = get_builtin("manhattan61")
    assert load_scenario(save_scenario(original, tmp_path / "m", arrays="csv")) == original


def test_odd_names_and_descriptions_round_trip(tmp_path):
    scenario = read_scenario(TINY3).replace(
        name='a "quoted" name\\ with = signs',
        description="two\nlines,\ttabs and \x01 control, ünïcödé",
        zone_names=(" leading space", "comma, inside", 'quote " inside\n# not a comment'),
    )
    for arrays in ("npz", "csv"):
        assert load_scenario(save_scenario(scenario, tmp_path / arrays, arrays=arrays)) == scenario


def test_hand_written_files_may_have_a_bom_crlf_and_comments(tiny):
    original = load_scenario(tiny)
    zones = tiny / "zones.csv"
    zones.write_bytes(b"\xef\xbb\xbf" + zones.read_bytes().replace(b"\n", b"\r\n"))
    demand = tiny / "demand.csv"
    demand.write_text('# a comment, with "quotes", and commas\n' + demand.read_text())
    assert load_scenario(tiny) == original


def test_polygons_round_trip(tiny_npz):
    polygons = read_polygons(tiny_npz / "zones.geojson", (1, 2, 3))
    assert sorted(polygons) == [1, 2, 3]
    assert polygons[2][0].shape == (4, 2)


def test_save_replaces_a_scenario_folder_but_not_other_files(tmp_path):
    scenario = read_scenario(TINY3)
    target = save_scenario(scenario, tmp_path / "out", arrays="csv")
    save_scenario(scenario, target)  # now npz: the csv files are gone, the folder loads
    assert not (target / "demand.csv").exists()
    assert load_scenario(target) == scenario
    (target / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="notes.txt"):
        save_scenario(scenario, target)
    assert (target / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left behind


# ================================================================================== malformed
def edit(folder: Path, name: str, old: str, new: str) -> None:
    path = folder / name
    text = path.read_text()
    assert old in text, (name, old)
    path.write_text(text.replace(old, new, 1))


# fmt: off
CSV_CASES = [
    # (id, file, old text, new text, field named, row named or None)
    ("missing key", "scenario.toml", "fleet_size = 6\n", "", "fleet_size", None),
    ("unknown key", "scenario.toml", "fleet_size = 6", "fleet_sise = 6", "fleet_sise", None),
    ("not toml", "scenario.toml", "fleet_size = 6", "fleet_size = ", "toml", None),
    ("fleet as text", "scenario.toml", "fleet_size = 6", 'fleet_size = "six"', "fleet_size", None),
    ("negative fleet", "scenario.toml", "fleet_size = 6", "fleet_size = -6", "fleet_size", None),
    ("nan energy", "scenario.toml", "= 0.09", "= nan", "energy_cost_per_km", None),
    ("negative patience", "scenario.toml", "= 30.0", "= -30.0", "max_wait_min", None),
    ("hours", "scenario.toml", 'time = "min"', 'time = "h"', "units.time", None),
    ("miles", "scenario.toml", 'distance = "km"', 'distance = "mi"', "units.distance", None),
    ("euros", "scenario.toml", 'money = "USD"', 'money = "EUR"', "units.money", None),
    ("empty units", "scenario.toml", 'time = "min"\ndistance = "km"\nmoney = "USD"\n', "",
     "units.time", None),
    ("units not a table", "scenario.toml", '[units]                 # the only units savmarl '
     'reads: declare them, so nothing is guessed\ntime = "min"\ndistance = "km"\nmoney = "USD"',
     'units = "metric"', "units", None),
    ("extra unit", "scenario.toml", 'money = "USD"', 'money = "USD"\nspeed = "kmh"', "units.speed",
     None),
    ("bad vot", "scenario.toml", '"fixed"', '"normal"', "value_of_time.distribution", None),
    ("fixed vot spread", "scenario.toml", "sigma = 0.0", "sigma = 0.5", "value_of_time.sigma",
     None),
    ("format", "scenario.toml", '"savmarl.scenario"', '"other"', "format", None),
    ("version", "scenario.toml", "format_version = 1", "format_version = 2", "format_version",
     None),
    ("array form", "scenario.toml", 'arrays = "csv"', 'arrays = "xml"', "arrays", None),
    ("empty name", "scenario.toml", 'name = "tiny3"', 'name = " "', "name", None),
    ("no column", "zones.csv", ", initial_vehicles", "", "initial_vehicles", 1),
    ("unknown column", "zones.csv", "x_km", "x_mi", "x_mi", 1),
    ("text x", "zones.csv", "0.0,   2.0", "abc,   2.0", "x_km", 2),
    ("duplicate id", "zones.csv", "3,  South", "2,  South", "id", 4),
    ("negative spaces", "zones.csv", "0.0, 3,", "0.0, -3,", "parking_spaces", 3),
    ("fractional spaces", "zones.csv", "0.0, 3,", "0.0, 3.5,", "parking_spaces", 3),
    ("nan fee", "zones.csv", "2.50", "nan", "parking_fee_per_hour", 3),
    ("blank name", "zones.csv", "Centre", " ", "name", 3),
    ("truncated row", "zones.csv", "0.00,                 2\n", "0.00\n", "row", 4),
    ("placement", "zones.csv", "1.00,                 2", "1.00,                 3",
     "initial_vehicles", None),
    ("unknown origin", "demand.csv", "*, 1, 3,", "*, 9, 3,", "origin_id", 9),
    ("hour 168", "demand.csv", "8, 1, 2,", "168, 1, 2,", "hour_of_week", 11),
    ("negative rate", "demand.csv", "*, 2, 1, 0.5", "*, 2, 1, -0.5", "trips_per_hour", 6),
    ("duplicate rate", "demand.csv", "8, 3, 2, 2.0", "8, 1, 2, 2.0", "trips_per_hour", 12),
    ("text rate", "demand.csv", "*, 2, 3, 0.5", "*, 2, 3, lots", "trips_per_hour", 7),
    ("nan rate", "demand.csv", "8, 1, 2, 3.0", "8, 1, 2, nan", "trips_per_hour", 11),
    ("missing time", "travel_time.csv", "*, 3, 3, 4.0\n", "", "minutes", None),
    ("zero time", "travel_time.csv", "*, 2, 2, 4.0", "*, 2, 2, 0", "minutes", 9),
    ("hour 24", "travel_time.csv", "8, 1, 2,", "24, 1, 2,", "hour_of_day", 14),
    ("unknown destination", "travel_time.csv", "*, 1, 3,", "*, 1, 7,", "destination_id", 7),
    ("missing distance", "distance.csv", "3, 3, 1.0\n", "", "km", None),
    ("negative distance", "distance.csv", "1, 3, 5.0", "1, 3, -5.0", "km", 5),
    ("bad quote", "distance.csv", "2, 2, 1.0", '2, "2, 1.0', "csv", None),
    ("wrong header", "distance.csv", "origin_id, destination_id, km", "from, to, km", "from", 2),
]
# fmt: on


@pytest.mark.parametrize(
    ("file", "old", "new", "field", "row"),
    [pytest.param(*case[1:], id=case[0]) for case in CSV_CASES],
)
def test_malformed_csv_scenario_is_rejected(tiny, file, old, new, field, row):
    edit(tiny, file, old, new)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(tiny)
    error = caught.value
    assert Path(error.source).name == file, str(error)
    assert error.field == field, str(error)
    if row is not None:
        assert error.row == row, str(error)
    assert file in str(error) and f"'{field}'" in str(error)


def _cut(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _rewrite_npz(path: Path, **changes) -> None:
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays.update(changes)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})


# fmt: off
FILE_CASES = [
    # (id, action on the npz-form folder, file named, field named)
    ("truncated npz", lambda f: _cut(f / "arrays.npz"), "arrays.npz", "arrays"),
    ("not a zip", lambda f: (f / "arrays.npz").write_bytes(b"garbage" * 50), "arrays.npz",
     "arrays"),
    ("empty npz", lambda f: (f / "arrays.npz").write_bytes(b""), "arrays.npz", "arrays"),
    ("one npy", lambda f: np.save(open(f / "arrays.npz", "wb"), np.ones(3)), "arrays.npz",
     "arrays"),
    ("no demand array", lambda f: _rewrite_npz(f / "arrays.npz", demand_per_hour=None),
     "arrays.npz", "demand_per_hour"),
    ("extra array", lambda f: _rewrite_npz(f / "arrays.npz", speed=np.ones(3)), "arrays.npz",
     "speed"),
    ("wrong shape", lambda f: _rewrite_npz(f / "arrays.npz", demand_per_hour=np.ones((24, 3, 3))),
     "arrays.npz", "demand_per_hour"),
    ("nan time", lambda f: _rewrite_npz(f / "arrays.npz", travel_time_min=np.full((24, 3, 3),
     np.nan)), "arrays.npz", "travel_time_min"),
    ("text array", lambda f: _rewrite_npz(f / "arrays.npz", distance_km=np.full((3, 3), "x")),
     "arrays.npz", "distance_km"),
    ("stray csv", lambda f: (f / "demand.csv").write_text("x"), "scenario.toml", "arrays"),
    ("no zones", lambda f: (f / "zones.csv").unlink(), "zones.csv", "file"),
    ("no manifest", lambda f: (f / "scenario.toml").unlink(), "scenario.toml", "file"),
    ("binary zones", lambda f: (f / "zones.csv").write_bytes(b"id,name\xff\xfe"), "zones.csv",
     "file"),
    ("empty zones", lambda f: (f / "zones.csv").write_text(""), "zones.csv", "header"),
    ("bad json", lambda f: (f / "zones.geojson").write_text("{"), "zones.geojson", "geojson"),
    ("polygon of unknown zone", lambda f: _edit_text(f / "zones.geojson", '"zone_id":3',
     '"zone_id":33'), "zones.geojson", "properties.zone_id"),
    ("point geometry", lambda f: _edit_text(f / "zones.geojson", '"MultiPolygon"', '"Point"'),
     "zones.geojson", "geometry.type"),
    ("short ring", lambda f: _edit_text(f / "zones.geojson", "[[[[0.0,2.0],[1.0,2.0],",
     "[[[[0.0,2.0]]],[[[1.0,2.0],"), "zones.geojson", "geometry.coordinates"),
]
# fmt: on


def _edit_text(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("action", "file", "field"), [pytest.param(*case[1:], id=case[0]) for case in FILE_CASES]
)
def test_malformed_npz_scenario_is_rejected(tiny_npz, action, file, field):
    action(tiny_npz)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(tiny_npz)
    error = caught.value
    assert Path(error.source).name == file, str(error)
    assert error.field == field, str(error)


def test_a_file_that_is_not_a_scenario_is_rejected(tmp_path):
    path = tmp_path / "trips.csv"
    path.write_text("a,b\n")
    with pytest.raises(ScenarioError, match="field 'path'"):
        load_scenario(path)


def test_error_names_value_and_line(tiny):
    edit(tiny, "demand.csv", "*, 2, 1, 0.5", "*, 2, 1, -0.5")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(tiny)
    message = str(caught.value)
    assert message.startswith(str(tiny / "demand.csv"))
    assert "field 'trips_per_hour' at row 6: got -0.5, expected numbers >= 0" in message


# ================================================================================== property
NASTY = ["", "nan", "inf", "-1", "0", "1e400", "99999999999999999999", "*", "abc", '"', ",", "3.5",
         "\x00", "[", "=", "ñ", "\n", "1", "2", "168"]  # fmt: skip


@st.composite
def mutations(draw):
    """A file of the example and a change to it: a token replaced, bytes cut, or bytes mixed."""
    name = draw(st.sampled_from(["scenario.toml", "zones.csv", "demand.csv", "travel_time.csv",
                                 "distance.csv", "arrays.npz", "zones.geojson"]))  # fmt: skip
    kind = draw(st.sampled_from(["token", "truncate", "bytes"]))
    return name, kind, draw(st.randoms(use_true_random=False))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations(), st.sampled_from(NASTY))
def test_loader_returns_a_scenario_or_raises_scenario_error(mutation, token):
    name, kind, rng = mutation
    with tempfile.TemporaryDirectory() as tmp:
        source = TINY3 if name.endswith(".csv") and name != "zones.csv" else None
        folder = Path(tmp) / "s"
        if source is not None:
            shutil.copytree(source, folder)
        else:
            square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
            save_scenario(
                read_scenario(TINY3), folder, polygons={1: [square], 2: [square], 3: [square]}
            )
        path = folder / name
        data = path.read_bytes()
        if kind == "truncate":
            data = data[: rng.randrange(len(data) + 1)]
        elif kind == "bytes":
            at = rng.randrange(len(data) + 1)
            noise = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
            data = data[:at] + noise + data[at + rng.randrange(16) :]
        else:
            text = data.decode("latin-1")
            tokens = [t for t in _tokens(text)]
            if tokens:
                start, end = rng.choice(tokens)
                text = text[:start] + token + text[end:]
            data = text.encode("latin-1")  # latin-1 maps bytes to characters one to one
        path.write_bytes(data)
        try:
            result = load_scenario(folder)
        except ScenarioError:
            return
        assert isinstance(result, Scenario)


def _tokens(text: str) -> list[tuple[int, int]]:
    """Spans of the runs of characters between separators."""
    spans, start = [], None
    for i, char in enumerate(text + ","):
        if char in ',\n="[]{} :':
            if start is not None:
                spans.append((start, i))
            start = None
        elif start is None:
            start = i
    return spans


def test_npz_member_bytes_are_reproducible(tmp_path):
    scenario = read_scenario(TINY3)
    first = save_scenario(scenario, tmp_path / "a") / "arrays.npz"
    second = save_scenario(scenario, tmp_path / "b") / "arrays.npz"
    assert first.read_bytes() == second.read_bytes()
    with zipfile.ZipFile(io.BytesIO(first.read_bytes())) as archive:
        assert sorted(archive.namelist()) == [
            "demand_per_hour.npy",
            "distance_km.npy",
            "travel_time_min.npy",
        ]


def test_a_version_round_trips_through_a_folder(tmp_path):
    from savmarl.scenario import get_builtin, load_scenario, save_scenario

    atlanta21 = get_builtin("atlanta21")
    save_scenario(atlanta21, tmp_path / "a21")
    lines = (tmp_path / "a21" / "scenario.toml").read_text().splitlines()
    assert 'version = "2"' in lines
    assert load_scenario(tmp_path / "a21").version == "2"
    unversioned = atlanta21.replace(version="")
    save_scenario(unversioned, tmp_path / "plain")
    lines = (tmp_path / "plain" / "scenario.toml").read_text().splitlines()
    assert not [line for line in lines if line.startswith("version")]
    assert load_scenario(tmp_path / "plain").version == ""


def test_any_npz_level_reads_back_the_same_scenario(tmp_path):
    scenario = get_builtin("atlanta21")
    fast = save_scenario(scenario, tmp_path / "fast", compresslevel=1)
    small = save_scenario(scenario, tmp_path / "small")  # level 9, the default
    assert (fast / "arrays.npz").read_bytes() != (small / "arrays.npz").read_bytes()
    for folder in (fast, small):
        loaded = load_scenario(folder)
        assert loaded == scenario
        assert loaded.content_digest() == scenario.content_digest()
    for level in (-1, 10, True, 1.5):
        with pytest.raises(ConfigError, match="compresslevel"):
            save_scenario(scenario, tmp_path / "bad", compresslevel=level)
    assert not (tmp_path / "bad").exists()
