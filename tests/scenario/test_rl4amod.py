"""RL4AMOD's city files as savmarl scenarios: the mapping on a small hand-made file whose
answers are worked out by hand, bad files refused with one error naming file and field, the
command, and (where RL4AMOD's data sits beside the repository) each of the ten cities imported
and compared with its shipped built-in."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from savmarl.errors import ScenarioError
from savmarl.scenario import get_builtin, load_scenario, read_scenario
from savmarl.scenario.builtins import builtin_folder
from savmarl.scenario.builtins.build_rl4amod import CITIES, source_file
from savmarl.scenario.folder import read_neighbours
from savmarl.scenario.model import HOURS_PER_DAY
from savmarl.scenario.rl4amod import (
    SPEED_KMH,
    city_parameters,
    import_rl4amod,
    import_rl4amod_to_folder,
    nearest_hours,
    read_parameters,
)
from savmarl.sim import Simulator
from tests.commands import in_process, one_line_error

DATA = Path(__file__).resolve().parents[3] / "shared/data/rl4amod_macro_2024"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="RL4AMOD's data is not beside the repo")

PARAMS = {"town": {"demand_ratio": 2.0, "json_hr": 19, "beta": 0.25, "test_tstep": 4}}
REB = {(0, 0): 2.0, (0, 1): 6.0, (1, 0): 9.0, (1, 1): 3.0}  # empty minutes at 19:00


def town() -> dict:
    """Two zones (2 x 1). At 19:00-19:59, 0.1 requests a minute from 0 to 1 at $10 taking 8
    min, plus at 19:30 one record of 0.3 at $20 taking 12 min; at 20:00 0.2 from 1 to 0 at $15
    taking 10 min. Empty times for hours 19 and 20; 41 vehicles at 19:00."""
    demand = [
        {"time_stamp": 1140 + m, "origin": 0, "destination": 1, "demand": 0.1,
         "travel_time": 8, "price": 10.0} for m in range(60)
    ]  # fmt: skip
    demand.append({"time_stamp": 1170, "origin": 0, "destination": 1, "demand": 0.3,
                   "travel_time": 12, "price": 20.0})  # fmt: skip
    demand.append({"time_stamp": 1200, "origin": 1, "destination": 0, "demand": 0.2,
                   "travel_time": 10, "price": 15.0})  # fmt: skip
    reb = [
        {"time_stamp": hour, "origin": o, "destination": d, "reb_time": t + (hour - 19)}
        for hour in (19, 20) for (o, d), t in REB.items()
    ]  # fmt: skip
    return {
        "nlat": 2, "nlon": 1, "demand": demand,
        "totalAcc": [{"hour": 19, "acc": 41}, {"hour": 20, "acc": 50}],
        "rebTime": reb, "topology_graph": [{"i": 0, "j": 1}, {"i": 1, "j": 0}, {"i": 0, "j": 1}],
    }  # fmt: skip


def write(tmp_path: Path, data, name: str = "scenario_town.json.gz") -> Path:
    path = tmp_path / name
    text = data if isinstance(data, str) else json.dumps(data)
    if name.endswith(".gz"):
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)
    return path


@pytest.fixture
def files(tmp_path):
    """The town's file and its parameters file."""
    return write(tmp_path, town()), write(tmp_path, PARAMS, "params.json")


@pytest.fixture
def imported(files):
    path, params = files
    return import_rl4amod(path, "town", params=params)


# ==================================================================================== mapping
def test_demand_is_the_hours_per_minute_demand_summed_times_the_ratio_every_day(imported):
    demand = imported.scenario.demand_per_hour
    # hour 19: 60 minutes x 0.1 + 0.3 = 6.3, times 2; hour 20: 0.2 x 2
    for day in range(7):
        assert demand[day * 24 + 19, 0, 1] == pytest.approx(12.6)
        assert demand[day * 24 + 20, 1, 0] == pytest.approx(0.4)
    assert demand.sum() == pytest.approx(7 * 13.0)  # nothing else, in no other hour
    assert imported.covered_hours == (19, 20)


def test_fares_and_trip_times_are_demand_weighted_means_over_the_hour(imported):
    s = imported.scenario
    # (6 x $10 + 0.3 x $20) / 6.3 and (6 x 8 + 0.3 x 12) / 6.3 minutes
    assert s.fare_per_trip[19, 0, 1] == pytest.approx(66 / 6.3)
    assert s.travel_time_min[19, 0, 1] == pytest.approx(51.6 / 6.3)
    assert s.fare_per_trip[20, 1, 0] == pytest.approx(15.0)
    assert s.travel_time_min[20, 1, 0] == pytest.approx(10.0)
    assert s.fare_per_trip[19, 1, 0] == 0 and s.fare_per_trip[3].sum() == 0  # no demand, no fare


def test_a_pair_without_trips_takes_its_empty_time_and_other_hours_the_nearest(imported):
    s = imported.scenario
    assert s.travel_time_min[19, 1, 0] == REB[1, 0]  # no trip from 1 to 0 at 19:00
    assert s.travel_time_min[20, 0, 1] == REB[0, 1] + 1  # nor from 0 to 1 at 20:00
    # 08:00 is nearer 19:00 (11 h back) than 20:00 (12 h); 02:00 nearer 20:00 (6 h)
    assert np.array_equal(s.travel_time_min[8], s.travel_time_min[19])
    assert np.array_equal(s.travel_time_min[2], s.travel_time_min[20])
    assert np.array_equal(s.empty_travel_time_min[8], s.empty_travel_time_min[19])
    assert s.empty_travel_time_min[20, 1, 1] == REB[1, 1] + 1


def test_nearest_hours_ties_go_to_the_earlier_hour():
    hours = nearest_hours([19, 21])
    assert hours[20] == 19 and hours[19] == 19 and hours[21] == 21 and hours[22] == 21
    assert hours[8] == 21  # 11 h after 21:00, 13 h before 19:00
    assert nearest_hours([5])[17] == 5  # 12 h either way: the earlier, 05:00


def test_fleet_parking_costs_and_the_source_protocol(imported):
    s = imported.scenario
    assert s.fleet_size == 41 and s.initial_vehicles.tolist() == [21, 20]  # the 19:00 fleet
    assert s.parking_spaces.tolist() == [41, 41] and s.parking_fee_per_hour.sum() == 0
    assert s.energy_cost_per_km == 0 and s.vehicle_cost_per_min == 0.25  # beta, $ a minute
    assert s.start_hour == 19 and s.reference_step_minutes == 4
    # distances: the start hour's empty minutes at the stated speed
    expected = np.array([[REB[0, 0], REB[0, 1]], [REB[1, 0], REB[1, 1]]]) * SPEED_KMH / 60
    assert np.allclose(s.distance_km, expected)
    assert imported.neighbours == ((0, 1), (1, 0))  # repeats dropped


def test_the_step_defaults_to_three_minutes_without_test_tstep(tmp_path, files):
    path, _ = files
    params = write(tmp_path, {"town": {"demand_ratio": 1, "json_hr": 20, "beta": 0}}, "p.json")
    s = import_rl4amod(path, "town", params=params).scenario
    assert s.reference_step_minutes == 3 and s.start_hour == 20 and s.fleet_size == 50


def test_the_folder_round_trip_keeps_everything(tmp_path, files, imported):
    path, params = files
    for arrays in ("npz", "csv"):
        out = tmp_path / f"town-{arrays}"
        import_rl4amod_to_folder(path, "town", out, params=params, arrays=arrays)
        assert read_scenario(out) == imported.scenario
        assert read_scenario(out).content_digest() == imported.scenario.content_digest()
        assert read_neighbours(out) == imported.neighbours


def test_importing_is_deterministic(files, imported):
    path, params = files
    again = import_rl4amod(path, "town", params=params).scenario
    assert again == imported.scenario
    assert again.content_digest() == imported.scenario.content_digest()


def test_the_shipped_parameters_hold_the_ten_cities():
    cities = read_parameters()
    assert set(CITIES) <= set(cities)
    assert cities["nyc_brooklyn"].step_minutes == 4 and cities["rome"].step_minutes == 3
    assert cities["san_francisco"].beta == 0.2 and cities["rome"].json_hr == 8


# ================================================================================== bad files
def _drop(key):
    def change(data):
        del data[key]

    return change


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return change


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (_drop("rebTime"), "'rebTime'"),
        (_drop("nlat"), "'nlat'"),
        (_set(("nlat",), "2"), "'nlat'"),
        (_set(("nlat",), 501), "'nlat'"),
        (lambda data: data.update(nlat=30, nlon=30), "900 zones"),
        (_set(("demand",), {}), "'demand'"),
        (_set(("demand", 3, "origin"), 2), "'demand.origin' at row 3"),
        (_set(("demand", 3, "destination"), -1), "'demand.destination' at row 3"),
        (_set(("demand", 5, "demand"), -0.5), "'demand.demand' at row 5"),
        (_set(("demand", 5, "demand"), True), "'demand.demand' at row 5"),
        (_set(("demand", 5, "travel_time"), 0), "'demand.travel_time' at row 5"),
        (_set(("demand", 5, "price"), 1e9), "'demand.price' at row 5"),
        (_set(("demand", 5, "time_stamp"), 1440), "'demand.time_stamp' at row 5"),
        (_set(("demand", 5), [1, 2]), "'demand' at row 5"),
        (_set(("rebTime", 2, "reb_time"), -1), "'rebTime.reb_time' at row 2"),
        (_set(("rebTime", 2, "time_stamp"), 24), "'rebTime.time_stamp' at row 2"),
        (_set(("rebTime", 1), {"time_stamp": 19, "origin": 0, "destination": 0, "reb_time": 1}),
         "'rebTime' at row 1"),
        (_set(("totalAcc",), [{"hour": 20, "acc": 5}]), "'totalAcc'"),
        (_set(("totalAcc", 0, "acc"), 0), "'totalAcc.acc' at row 0"),
        (_set(("topology_graph", 0, "j"), 7), "'topology_graph.j' at row 0"),
        (_drop("topology_graph"), "'topology_graph'"),
    ],
)  # fmt: skip
def test_a_bad_city_file_is_one_error_naming_file_and_field(tmp_path, change, needle):
    data = town()
    change(data)
    path = write(tmp_path, data)
    params = write(tmp_path, PARAMS, "params.json")
    with pytest.raises(ScenarioError) as error:
        import_rl4amod(path, "town", params=params)
    assert str(path) in str(error.value) and needle in str(error.value)


@pytest.mark.parametrize(
    ("text", "needle"),
    [("{not json", "invalid JSON"), ('{"nlat": NaN}', "NaN"), ("[1, 2]", "JSON object"),
     ("[" * 100000, "nested")],
)  # fmt: skip
def test_a_file_that_is_no_json_object_is_one_error(tmp_path, text, needle):
    path = write(tmp_path, text, "scenario_town.json")
    params = write(tmp_path, PARAMS, "params.json")
    with pytest.raises(ScenarioError) as error:
        import_rl4amod(path, "town", params=params)
    assert str(path) in str(error.value) and needle in str(error.value)


def test_a_damaged_gzip_and_a_missing_file_are_one_error(tmp_path):
    params = write(tmp_path, PARAMS, "params.json")
    broken = tmp_path / "scenario_town.json.gz"
    broken.write_bytes(gzip.compress(json.dumps(town()).encode())[:200])
    for path in (broken, tmp_path / "none.json"):
        with pytest.raises(ScenarioError, match="none.json|scenario_town.json.gz"):
            import_rl4amod(path, "town", params=params)


def test_a_file_too_large_decompressed_is_refused_as_it_passes_the_limit(tmp_path, monkeypatch):
    import savmarl.scenario.rl4amod as rl4amod

    monkeypatch.setattr(rl4amod, "MAX_FILE_BYTES", 2_000)
    path = write(tmp_path, town())  # some 7 kB, compressed to 1 kB
    assert path.stat().st_size < 2_000
    with pytest.raises(ScenarioError, match="over 2000 bytes decompressed"):
        import_rl4amod(path, "town", params=write(tmp_path, PARAMS, "params.json"))


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ({"other": PARAMS["town"]}, "'city'"),
        ({"town": {**PARAMS["town"], "test_tstep": 7}}, "'town.test_tstep'"),
        ({"town": {**PARAMS["town"], "json_hr": 24}}, "'town.json_hr'"),
        ({"town": {**PARAMS["town"], "demand_ratio": 0}}, "'town.demand_ratio'"),
        ({"town": {**PARAMS["town"], "beta": -1}}, "'town.beta'"),
        ({"town": {**PARAMS["town"], "alpha": 1}}, "'town.alpha'"),
        ({"town": {"json_hr": 19, "beta": 0}}, "'town.demand_ratio'"),
        ({"town": [1]}, "'town'"),
    ],
)
def test_bad_parameters_are_one_error_naming_the_parameter(tmp_path, params, needle):
    path = write(tmp_path, town())
    params_file = write(tmp_path, params, "params.json")
    with pytest.raises(ScenarioError) as error:
        import_rl4amod(path, "town", params=params_file)
    assert str(params_file) in str(error.value) and needle in str(error.value)


def test_a_start_hour_without_a_fleet_is_refused(tmp_path):
    params = write(tmp_path, {"town": {**PARAMS["town"], "json_hr": 8}}, "params.json")
    with pytest.raises(ScenarioError, match="totalAcc.*start hour 8"):
        import_rl4amod(write(tmp_path, town()), "town", params=params)


# ================================================================================= the command
def test_the_command_imports_and_the_folder_validates(tmp_path, files, capsys):
    path, params = files
    out = tmp_path / "town"
    code = in_process("scenario", "import", "--rl4amod", path, "--city", "town",
                      "--params", params, "--out", out)  # fmt: skip
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    assert in_process("scenario", "validate", out) == 0
    assert "town: 2 zones, 41 SAVs" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ((), "--city"),
        (("--city", "town", "--zones", "z.csv"), "--zones"),
        (("--city", "town", "--fleet-size", "3"), "--fleet-size"),
        (("--city", "paris"), "paris"),
    ],
)
def test_command_errors_are_one_line_with_exit_2(tmp_path, files, capsys, extra, needle):
    path, params = files
    code = in_process("scenario", "import", "--rl4amod", path, "--params", params,
                      "--out", tmp_path / "o", *extra)  # fmt: skip
    assert code == 2
    assert needle in one_line_error(capsys, "scenario")


def test_a_bad_file_at_the_command_is_one_line(tmp_path, capsys):
    path = write(tmp_path, "{oops", "scenario_town.json")
    code = in_process("scenario", "import", "--rl4amod", path, "--city", "rome", "--out",
                      tmp_path / "o")  # fmt: skip
    assert code == 2
    assert "scenario_town.json" in one_line_error(capsys, "scenario")


def test_trip_options_need_trips_and_rl4amod_options_need_rl4amod(tmp_path, capsys):
    assert in_process("scenario", "import", "--trips", "t.csv", "--out", tmp_path / "o") == 2
    assert "--zones" in one_line_error(capsys, "scenario")
    code = in_process("scenario", "import", "--trips", "t.csv", "--zones", "z.csv",
                      "--city", "rome", "--out", tmp_path / "o")  # fmt: skip
    assert code == 2 and "--city" in one_line_error(capsys, "scenario")


# ================================================================================ the built-ins
@pytest.mark.parametrize("city", CITIES)
def test_each_built_in_loads_validates_and_runs_a_short_episode_under_stay(city, capsys):
    scenario = get_builtin(city)
    params = city_parameters(city)
    assert scenario.name == city and scenario.version == "1"
    assert scenario.start_hour == params.json_hr
    assert scenario.reference_step_minutes == params.step_minutes
    assert scenario.vehicle_cost_per_min == params.beta
    assert scenario.fare_per_trip is not None and scenario.empty_travel_time_min is not None
    assert (builtin_folder(city) / "LICENSE").read_text().startswith("MIT License")
    assert "MIT License" in scenario.description
    n = scenario.n_zones
    edges = read_neighbours(builtin_folder(city))
    assert edges and all(0 <= i < n and 0 <= j < n for i, j in edges)
    assert in_process("scenario", "validate", city) == 0
    assert in_process("scenario", "show", city) == 0
    capsys.readouterr()
    # three hours from the city's start under the default dynamics, no vehicle relocated
    sim = Simulator(scenario, start_hour=scenario.start_hour)
    sim.reset(seed=0)
    hours = [sim.step(np.arange(n)) for _ in range(3)]
    assert sum(h.served for h in hours) > 0 and sum(h.revenue for h in hours) > 0
    assert sum(h.relocations for h in hours) == 0
    assert sum(sim.vehicles_by_state().values()) == scenario.fleet_size


# ================================================================================== the data
@needs_data
@pytest.mark.parametrize("city", CITIES)
def test_each_city_imports_to_its_built_in(city):
    path = source_file(DATA, city)
    raw = json.loads(gzip.decompress(path.read_bytes()))
    imported = import_rl4amod(path, city)
    s = imported.scenario
    assert s == get_builtin(city).replace(version="")
    assert s.content_digest() == get_builtin(city).content_digest()
    assert s.content_digest() == import_rl4amod(path, city).scenario.content_digest()
    params = city_parameters(city)
    fleet = {item["hour"]: item["acc"] for item in raw["totalAcc"]}
    assert s.fleet_size == fleet[params.json_hr] == int(s.initial_vehicles.sum())
    hours = sorted({item["time_stamp"] // 60 for item in raw["demand"]})
    assert imported.covered_hours == tuple(hours)
    assert raw["nlat"] * raw["nlon"] == s.n_zones
    # one pair and hour recomputed from the records: rate, weighted fare, weighted time
    first = raw["demand"][0]
    hour, o, d = first["time_stamp"] // 60, first["origin"], first["destination"]
    same = [
        r for r in raw["demand"]
        if r["time_stamp"] // 60 == hour and (r["origin"], r["destination"]) == (o, d)
    ]  # fmt: skip
    volume = sum(r["demand"] for r in same)
    assert s.demand_per_hour[hour, o, d] == pytest.approx(volume * params.demand_ratio)
    fare = sum(r["demand"] * r["price"] for r in same) / volume
    assert s.fare_per_trip[hour, o, d] == pytest.approx(fare)
    minutes = sum(r["demand"] * r["travel_time"] for r in same) / volume
    assert s.travel_time_min[hour, o, d] == pytest.approx(minutes)
    uncovered = [h for h in range(HOURS_PER_DAY) if h not in hours]
    assert s.demand_per_hour.reshape(7, 24, s.n_zones, s.n_zones)[:, uncovered].sum() == 0
    reb = {(r["time_stamp"], r["origin"], r["destination"]): r["reb_time"] for r in raw["rebTime"]}
    assert s.empty_travel_time_min[params.json_hr, 0, 1] == reb[params.json_hr, 0, 1]
    edges = {(e["i"], e["j"]) for e in raw["topology_graph"]}
    assert set(imported.neighbours) == edges


@needs_data
def test_the_builder_writes_the_shipped_folders(tmp_path):
    from savmarl.scenario.builtins.build_rl4amod import main

    assert main(["--data", str(DATA), "--out", str(tmp_path), "--city", "rome"]) == 0
    shipped = builtin_folder("rome")
    for name in ("scenario.toml", "zones.csv", "arrays.npz", "neighbours.csv", "SOURCE.md",
                 "LICENSE"):  # fmt: skip
        assert (tmp_path / "rome" / name).read_bytes() == (shipped / name).read_bytes(), name
    assert load_scenario(str(tmp_path / "rome")) == get_builtin("rome")


def test_the_command_reports_as_json_and_never_writes_over_its_input(tmp_path, files, capsys):
    path, params = files
    out = tmp_path / "town"
    code = in_process("scenario", "import", "--rl4amod", path, "--city", "town", "--params",
                      params, "--out", out, "--json")  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["covered_hours"] == [19, 20] and report["fleet_size"] == 41
    assert report["digest"] == read_scenario(out).content_digest()
    # the folder holding the input file is no place to write the scenario
    code = in_process("scenario", "import", "--rl4amod", path, "--city", "town", "--params",
                      params, "--out", tmp_path)  # fmt: skip
    assert code == 2
    one_line_error(capsys, "scenario")
    assert path.is_file()


def test_a_built_in_runs_under_its_source_protocol():
    # upstream's dynamics: the reference step, each zone serving its own clients, a client
    # lost at the end of the step; 20 steps from the start hour, as RL4AMOD's episodes
    scenario = get_builtin("nyc_brooklyn")
    sim = Simulator(
        scenario, start_hour=scenario.start_hour, step_minutes=scenario.reference_step_minutes,
        matching="zone", patience="step",
    )  # fmt: skip
    sim.reset(seed=0)
    steps = [sim.step(np.arange(scenario.n_zones)) for _ in range(20)]
    assert sim.time_min == 80 and sim.hour_of_day == 20
    revenue = sum(s.revenue for s in steps)
    assert revenue > 0
    assert sum(s.vehicle_time_cost for s in steps) > 0
    assert sum(s.profit for s in steps) < revenue
