"""Importing trip records: demand averaged over the days present, travel times from durations
with a documented fallback, and every unusable record counted by reason."""

from __future__ import annotations

import datetime as dt
import gzip
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from savmarl.errors import ConfigError, ScenarioError
from savmarl.scenario import load_scenario, save_scenario
from savmarl.scenario.importer import (
    KM_PER_MILE,
    REASONS,
    ImportOptions,
    import_to_folder,
    import_trips,
    read_zone_table,
)
from savmarl.scenario.trips import (
    csv_reader,
    decoders,
    parse_float,
    parse_int,
    parse_time,
    present,
)
from tests.scenario.reference_importer import reference_import_trips

ZONES = "id,name,x_km,y_km\n1,North,0,2\n2,Centre,0,0\n3,South,0,-2\n"
TLC_HEADER = (
    "VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,trip_distance,"
    "PULocationID,DOLocationID"
)
GOOD_TLC = [
    # 2018-01-01 and 2018-01-08 are Mondays: three 08:00 trips North -> Centre over two Mondays
    "1,2018-01-01 08:10:00,2018-01-01 08:22:00,1,1.5,1,2",
    "1,2018-01-01 08:40:00,2018-01-01 08:50:00,1,1.5,1,2",
    "2,2018-01-08 08:05:00,2018-01-08 08:19:00,1,2.0,1,2",
    "2,2018-01-02 17:30:00,2018-01-02 17:45:00,1,1.2,2,3",  # Tuesday
    "2,2018-01-06 23:59:00,2018-01-07 00:09:00,1,,2,1",  # Saturday, no distance
]
BAD_TLC = {
    # one record per reason, on a Wednesday, so no bad record adds a Wednesday to the divisors
    "unknown_zone": "1,2018-01-03 09:00:00,2018-01-03 09:10:00,1,1.0,264,2",
    "negative_duration": "1,2018-01-03 09:00:00,2018-01-03 08:50:00,1,1.0,1,2",
    "unparsable_time": "1,03/01/2018 9 o'clock,2018-01-03 08:50:00,1,1.0,1,2",
    "zero_duration": "1,2018-01-03 09:00:00,2018-01-03 09:00:00,1,1.0,1,2",
    "bad_distance": "1,2018-01-03 09:00:00,2018-01-03 09:10:00,1,-1,1,2",
    "malformed_row": "1,2018-01-03 09:00:00",
}


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    zones = tmp_path / "zones.csv"
    zones.write_text(ZONES)
    good = tmp_path / "good.csv"
    good.write_text("\n".join([TLC_HEADER, *GOOD_TLC]) + "\n")
    mixed = tmp_path / "trips.csv"
    mixed.write_text("\n".join([TLC_HEADER, *GOOD_TLC, *BAD_TLC.values()]) + "\n")
    return {"zones": zones, "good": good, "mixed": mixed}


def test_tlc_demand_is_averaged_over_the_days_of_each_weekday(files):
    scenario, report = import_trips(files["mixed"], files["zones"])
    assert report.days_per_weekday == (2, 1, 0, 0, 0, 1, 0)
    d = scenario.demand_per_hour
    assert d[8, 0, 1] == pytest.approx(3 / 2)  # three Monday-08:00 trips over two Mondays
    assert d[24 + 17, 1, 2] == pytest.approx(1.0)  # one Tuesday
    assert d[5 * 24 + 23, 1, 0] == pytest.approx(1.0)  # the Saturday trip starts at 23:59
    assert d.sum() == pytest.approx(3 / 2 + 1 + 1)
    assert scenario.trips_per_day()[2] == 0  # the Wednesday records were all bad
    assert report.first_day == "2018-01-01" and report.last_day == "2018-01-08"


def test_travel_time_from_durations_then_the_fallback_speed(files):
    scenario, report = import_trips(files["good"], files["zones"])
    tt, km = scenario.travel_time_min, scenario.distance_km
    assert tt[8, 0, 1] == pytest.approx((12 + 10 + 14) / 3)
    assert tt[17, 1, 2] == pytest.approx(15.0)
    assert tt[23, 1, 0] == pytest.approx(10.0)
    assert km[0, 1] == pytest.approx((1.5 + 1.5 + 2.0) / 3 * KM_PER_MILE)
    assert km[1, 2] == pytest.approx(1.2 * KM_PER_MILE)
    assert km[1, 0] == pytest.approx(1.3 * 2.0)  # no distance recorded: 1.3 x straight line
    assert km[0, 2] == pytest.approx(1.3 * 4.0)
    assert km[1, 1] == pytest.approx(1.3 * 0.5 * 2.0)  # half the way to the nearest centroid
    assert tt[9, 0, 1] == pytest.approx(km[0, 1] / 18.0 * 60)  # no 09:00 trip: 18 km/h
    assert tt[3, 0, 2] == pytest.approx(km[0, 2] / 18.0 * 60)
    assert report.travel_time_from_trips == 3 and report.travel_time_fallback == 24 * 9 - 3
    assert report.distance_from_trips == 2 and report.distance_fallback == 7


def test_every_bad_record_is_counted_by_reason(files):
    _, report = import_trips(files["mixed"], files["zones"])
    assert report.records == len(GOOD_TLC) + len(BAD_TLC)
    assert report.used == len(GOOD_TLC)
    assert report.bad == {reason: int(reason in BAD_TLC) for reason in REASONS}
    assert report.bad_total == len(BAD_TLC)
    assert "trips.csv row 7: PULocationID = '264'" in report.examples["unknown_zone"][0]
    text = report.format()
    for reason in BAD_TLC:
        assert reason in text
    assert "no records on Wed, Thu, Fri, Sun" in text


@pytest.mark.parametrize("reason", sorted(BAD_TLC))
def test_strict_fails_on_any_bad_record(tmp_path, files, reason):
    path = tmp_path / f"{reason}.csv"
    path.write_text("\n".join([TLC_HEADER, *GOOD_TLC, BAD_TLC[reason]]) + "\n")
    import_trips(path, files["zones"])  # not strict: imported, the record set aside
    with pytest.raises(ScenarioError, match=reason) as caught:
        import_trips(path, files["zones"], strict=True)
    assert caught.value.source == str(path)
    assert caught.value.row == len(GOOD_TLC) + 2  # the line of the bad record


def test_generic_schema_with_durations_ids_and_distances(tmp_path, files):
    trips = tmp_path / "generic.csv"
    trips.write_text(
        "trip_id,departure_time,origin_zone,destination_zone,duration_min,distance_km\n"
        "a,2024-03-04T07:15:00,1,3,20,5.5\n"  # Monday
        "b,2024-03-04T07:45:00,1,3,10,\n"
        "c,2024-03-11T07:30:00,3,1,,4.5\n"  # Monday, no duration
        "a,2024-03-12T07:30:00,3,1,5,4.5\n"  # duplicate id
        "d,2024-03-13T07:30:00,3,1,-5,4.5\n"
        "e,2024-03-13T07:30:00,3,1,soon,4.5\n"
        "f,2024-03-13,3,1,5,4.5\n"  # a date without a time of day
        "g,2024-03-13T07:30:00,3,x,5,4.5\n"
    )
    scenario, report = import_trips(trips, files["zones"], schema="generic")
    assert report.bad["duplicate_id"] == 1 and report.bad["negative_duration"] == 1
    assert report.bad["bad_duration"] == 1 and report.bad["unparsable_time"] == 1
    assert report.bad["unknown_zone"] == 1 and report.used == 3
    assert report.days_per_weekday == (2, 0, 0, 0, 0, 0, 0)
    assert scenario.demand_per_hour[7, 0, 2] == pytest.approx(1.0)  # 2 trips, 2 Mondays
    assert scenario.travel_time_min[7, 0, 2] == pytest.approx(15.0)
    assert scenario.distance_km[0, 2] == pytest.approx(5.5)
    assert scenario.distance_km[2, 0] == pytest.approx(4.5)
    assert scenario.travel_time_min[7, 2, 0] == pytest.approx(4.5 / 18 * 60)


def test_parquet_gives_the_same_scenario_as_csv(tmp_path, files):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")

    def stamp(text: str) -> dt.datetime:
        return dt.datetime.fromisoformat(text)

    rows = [line.split(",") for line in GOOD_TLC]
    table = pa.table(
        {
            "tpep_pickup_datetime": pa.array([stamp(r[1]) for r in rows], pa.timestamp("ns")),
            "tpep_dropoff_datetime": pa.array([stamp(r[2]) for r in rows], pa.timestamp("us")),
            "trip_distance": [float(r[4]) if r[4] else None for r in rows],
            "PULocationID": [int(r[5]) for r in rows],
            "DOLocationID": [int(r[6]) for r in rows],
        }
    )
    path = tmp_path / "trips.parquet"
    pq.write_table(table, path)
    from_parquet, report = import_trips(path, files["zones"])
    from_csv, _ = import_trips(files["good"], files["zones"])
    assert report.used == len(GOOD_TLC)
    assert from_parquet == from_csv


def test_options_config_and_defaults(tmp_path, files):
    config = tmp_path / "city.toml"
    config.write_text(
        'fleet_size = 7\nparking_fee_per_hour = 3.5\nparking_spaces = 5\nname = "x"\n'
    )
    options = ImportOptions.from_config(config, fleet_size=9)  # an option beats the file
    scenario, report = import_trips(files["good"], files["zones"], options=options)
    assert scenario.fleet_size == 9 and report.fleet_rule == "as set"
    assert scenario.parking_spaces.tolist() == [5, 5, 5]
    assert scenario.parking_fee_per_hour.tolist() == [3.5, 3.5, 3.5]
    assert scenario.name == "x"
    default, report = import_trips(files["good"], files["zones"])
    hour_of_day = np.arange(168) % 24
    busy = (default.demand_per_hour * default.travel_time_min[hour_of_day]).sum(axis=(1, 2)) / 60
    assert default.fleet_size == max(1, math.ceil(1.5 * busy.max()))
    assert default.parking_spaces.sum() >= default.fleet_size
    assert default.max_wait_min == 30.0
    (tmp_path / "typo.toml").write_text("fleet_sise = 7\n")
    with pytest.raises(ScenarioError, match="fleet_sise") as caught:
        ImportOptions.from_config(tmp_path / "typo.toml")
    assert caught.value.source == str(tmp_path / "typo.toml")


def test_fleet_larger_than_the_spaces_names_the_option(files):
    options = ImportOptions(fleet_size=100, parking_spaces=2)
    with pytest.raises(ScenarioError, match="fleet_size") as caught:
        import_trips(files["good"], files["zones"], options=options, options_source="city.toml")
    assert caught.value.source == "city.toml"


def test_zone_table_in_lat_lon_and_its_errors(tmp_path):
    path = tmp_path / "zones.csv"
    path.write_text(
        "id,name,lat,lon,parking_fee_per_hour\n1,A,40.75,-73.99,4\n2,B,40.76,-73.99,1\n"
    )
    table = read_zone_table(path)
    assert table.projected
    gap = np.linalg.norm(table.centroids_km[1] - table.centroids_km[0])
    assert gap == pytest.approx(6371.0088 * math.radians(0.01), rel=1e-9)  # 1.112 km
    assert table.parking_fee_per_hour.tolist() == [4.0, 1.0]
    bad = {
        "id,name,lat\n1,A,40\n": "centroid",
        "id,name,x_km,y_km,lat,lon\n1,A,0,0,40,-73\n": "centroid",
        "id,name,x_km,y_km\n1,A,0,0\n1,B,1,1\n": "id",
        "id,name,x_km,y_km\n1,A,0,north\n": "y_km",
        "id,name,lat,lon\n1,A,95,-73\n": "lat, lon",
        "id,name,x_km,y_km,borough\n1,A,0,0,M\n": "borough",
        "id,x_km,y_km\n1,0,0\n": "name",
    }
    for text, field in bad.items():
        path.write_text(text)
        with pytest.raises(ScenarioError) as caught:
            read_zone_table(path)
        assert caught.value.field == field and caught.value.source == str(path), text


def test_coincident_centroids_fail_loudly(tmp_path, files):
    zones = tmp_path / "same.csv"
    zones.write_text("id,name,x_km,y_km\n1,North,0,0\n2,Centre,0,0\n3,South,0,-2\n")
    with pytest.raises(ScenarioError, match="same centroid"):
        import_trips(files["good"], zones)


def test_missing_column_and_no_usable_record(tmp_path, files):
    trips = tmp_path / "trips.csv"
    trips.write_text("pickup,PULocationID,DOLocationID\n2018-01-01 08:00:00,1,2\n")
    with pytest.raises(ScenarioError, match="tpep_pickup_datetime") as caught:
        import_trips(trips, files["zones"])
    assert caught.value.source == str(trips)
    trips.write_text(TLC_HEADER + "\n" + BAD_TLC["unknown_zone"] + "\n")
    with pytest.raises(ScenarioError, match="none usable"):
        import_trips(trips, files["zones"])


def test_import_writes_a_loadable_scenario_folder(tmp_path, files):
    out = tmp_path / "springfield"
    scenario, _ = import_to_folder(files["mixed"], files["zones"], out, arrays="csv")
    assert scenario.name == "springfield"
    assert "trips.csv" in scenario.description
    assert load_scenario(out) == scenario


# ============================================================ streaming: the same as row by row
# Values the fast paths parse, values they leave to Python, and records of every reason.
EDGE_TLC = [
    "1,01/05/2018 12:21:05 AM,01/05/2018 12:41:05 PM,1,0,3,1",  # NYC Open Data form; zero km
    "1,01/05/2018 12:21:05 PM,01/05/2018 01:41:05 PM,1,0.0,3,1",
    "1,2018-01-04T10:00:00.5,2018-01-04 10:20:00,1, 2.5,3, 2",  # fractions, spaces
    "1,2018-01-04T10:00:00+05:00,2018-01-04T10:20:00+04:00,1,2.675,3,2",  # offsets
    "1,2018-01-04T10:00:00+05:00,2018-01-04T10:20:00,1,1e1,3,2",  # one offset: unparsable
    "1,2018-02-30 10:00:00,2018-03-01 10:20:00,1,1,3,2",  # no such day
    "1,2018-01-31 24:00:00,2018-02-01 10:20:00,1,1,3,2",
    "1,2018-01-04 10:00:00,2018-01-04 10:20:00,1,nan,3,2",
    "1,2018-01-04 10:00:00,2018-01-04 10:20:00,1,0.1,003,+2",  # ids int() reads
    "1,2018-01-04 10:00:00,2018-01-04 10:20:00,1,0.1,3.0,2.5",
    "1,2018-01-04 10:00:00,2018-01-04 10:20:00,1,12345678901234567.123,1,2",
    "1,2018-01-04,2018-01-04 10:20:00,1,0.1,1,2",  # a date alone
    "1,2000-02-29 10:00:00,2000-02-29 10:20:00,1,3.3,1,3",  # leap days
    "1,1900-02-29 10:00:00,1900-03-01 10:20:00,1,3.3,1,3",
    "1,2018-01-04x10:00:00,2018-01-04 10:20:00,1,0.1,1,2",
    "1,2018-01-04 10:00:00,2018-01-04 10:20:00,1,0.1,1,2,extra",  # malformed
    "",  # blank lines hold no record but count as lines
    "   ",
]


def _random_tlc(count: int, seed: int = 0) -> list[str]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(count):
        start = dt.datetime(2018, 1, 1) + dt.timedelta(seconds=int(rng.integers(0, 60 * 86400)))
        end = start + dt.timedelta(seconds=int(rng.integers(-100, 4000)))
        origin, destination = rng.integers(0, 5, 2)  # 0 and 4: not in the zone table
        km = rng.choice(["", f"{rng.random() * 9:.2f}", "0", f"{rng.random() * 9:.7f}", "-0.5"])
        rows.append(f"1,{start:%Y-%m-%d %H:%M:%S},{end:%Y-%m-%d %H:%M:%S},1,{km},{origin},"
                    f"{destination}")  # fmt: skip
    return rows


def _assert_same_as_reference(trips, zones, **kwargs) -> None:
    try:
        expected = reference_import_trips(trips, zones, **kwargs)
    except ScenarioError as error:
        with pytest.raises(ScenarioError) as caught:
            import_trips(trips, zones, **kwargs)
        assert str(caught.value) == str(error)
        return
    scenario, report = import_trips(trips, zones, **kwargs)
    assert report == expected[1]
    assert scenario == expected[0]  # every array equal, bit for bit


@pytest.mark.parametrize("block", [1 << 20, 300])  # one block, and many (lines cut across)
def test_streaming_gives_what_the_row_by_row_reader_gave(tmp_path, files, monkeypatch, block):
    monkeypatch.setattr(csv_reader, "CSV_BLOCK", block)
    rows = [*GOOD_TLC, *BAD_TLC.values(), *EDGE_TLC, *_random_tlc(1500)]
    text = "\n".join([TLC_HEADER, *rows]) + "\n"
    quoted = (
        rows[:1000] + ['1,"2018-01-01 08:10:00",2018-01-01 08:22:00,1,"1\n.5",1,2'] + rows[1000:]
    )
    variants = {
        "plain.csv": text,
        "crlf.csv": text.replace("\n", "\r\n"),
        "bom.csv": "\ufeff" + text.rstrip("\n"),  # no newline at the end either
        "quoted.csv": "\n".join([TLC_HEADER, *quoted]) + "\n",  # csv module from the quote on
        "cr.csv": text.replace("\n", "\r"),
    }
    for name, content in variants.items():
        path = tmp_path / name
        path.write_text(content, newline="")
        _assert_same_as_reference(path, files["zones"])
        _assert_same_as_reference(path, files["zones"], strict=True)
    gz = tmp_path / "trips.csv.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    _assert_same_as_reference([gz, tmp_path / "quoted.csv"], files["zones"])


def test_streaming_parquet_and_generic_give_what_the_row_by_row_reader_gave(tmp_path, files):
    rng = np.random.default_rng(1)
    n = 3000
    start = np.datetime64("2018-01-01T00:00:00", "ns")
    pickup = start + rng.integers(0, 40 * 86400 * 10**9, n).astype("timedelta64[ns]")
    dropoff = pickup + rng.integers(-(10**11), 4 * 10**12, n).astype("timedelta64[ns]")
    table = pa.table(
        {
            "tpep_pickup_datetime": pa.array(pickup, pa.timestamp("ns"), mask=rng.random(n) < 0.02),
            "tpep_dropoff_datetime": pa.array(dropoff.astype("datetime64[us]")),
            "trip_distance": pa.array(
                rng.choice([0.0, 1.5, -1.0, np.nan, 2.25], n), mask=rng.random(n) < 0.05
            ),  # fmt: skip
            "PULocationID": pa.array(rng.integers(0, 5, n), pa.int32(), mask=rng.random(n) < 0.02),
            "DOLocationID": pa.array(rng.integers(0, 5, n).astype(float)),
        }
    )
    plain = tmp_path / "plain.parquet"
    pq.write_table(table, plain, row_group_size=700)
    aware = tmp_path / "aware.parquet"  # offsets that vary (DST): Python's datetimes decide
    zone = pa.timestamp("ns", "America/New_York")
    pq.write_table(table.set_column(0, "tpep_pickup_datetime", table[0].cast(zone))
                   .set_column(1, "tpep_dropoff_datetime", table[1].cast(zone)), aware)  # fmt: skip
    text = tmp_path / "text.parquet"
    stamps = [
        None if v is None else str(v)[:19]
        for v in table[0].cast(pa.timestamp("s"), safe=False).to_pylist()
    ]
    pq.write_table(table.set_column(0, "tpep_pickup_datetime", pa.array(stamps))
                   .set_column(3, "PULocationID", table[3].cast(pa.string())), text)  # fmt: skip
    categorical = tmp_path / "categorical.parquet"  # as pandas writes a category column
    as_text = pq.read_table(text)
    pq.write_table(
        as_text.set_column(3, "PULocationID", as_text[3].dictionary_encode()), categorical
    )
    assert pa.types.is_dictionary(pq.ParquetFile(categorical).schema_arrow[3].type)
    _assert_same_as_reference([plain, aware, text, categorical, files["mixed"]], files["zones"])
    _assert_same_as_reference(plain, files["zones"], strict=True)
    generic = tmp_path / "generic.csv"
    generic.write_text(
        "trip_id,departure_time,origin_zone,destination_zone,duration_min,distance_km\n"
        "a,2024-03-04T07:15:00,1,3,20,5.5\nb,2024-03-04T07:45:00,1,3,10,\n"
        "c,2024-03-11T07:30:00,3,1,,4.5\na,2024-03-12T07:30:00,3,1,5,4.5\n"
        "d,2024-03-13T07:30:00,3,1,-5,4.5\ne,2024-03-13T07:30:00,3,1,soon,4.5\n"
        "f,2024-03-13,3,1,5,4.5\ng,2024-03-13T07:30:00,3,x,5,4.5\n a ,2024-03-13T07:30:00,3,1,5,1\n"
        ",2024-03-13T07:30:00,3,1,0,4.5\nh,2024-03-13T07:30:00,3,1,inf,4.5\n"
        "i,2024-03-13T07:30:00,3,1,-0,4.5\nj,2024-03-13T07:30:00,3,1,7,-4.5\n"
    )
    again = tmp_path / "again.csv"  # its ids repeat the first file's: duplicates across files
    again.write_text(generic.read_text())
    _assert_same_as_reference([generic, again], files["zones"], schema="generic")


# ============================================================ many files, folders, globs, errors
def test_folders_globs_and_mixed_forms_count_days_across_files(tmp_path, files):
    folder = tmp_path / "months"
    folder.mkdir()
    (folder / "a.csv").write_text("\n".join([TLC_HEADER, *GOOD_TLC[:2]]) + "\n")  # a Monday
    rows = [line.split(",") for line in GOOD_TLC[2:]]  # the next Monday, Tuesday, Saturday
    pq.write_table(
        pa.table(
            {
                "tpep_pickup_datetime": pa.array([dt.datetime.fromisoformat(r[1]) for r in rows]),
                "tpep_dropoff_datetime": pa.array([dt.datetime.fromisoformat(r[2]) for r in rows]),
                "trip_distance": [float(r[4]) if r[4] else None for r in rows],
                "PULocationID": [int(r[5]) for r in rows],
                "DOLocationID": [int(r[6]) for r in rows],
            }
        ),
        folder / "b.parquet",
    )
    whole, _ = import_trips(files["good"], files["zones"])
    for trips in (folder, str(folder / "*"), [folder / "a.csv", folder / "b.parquet"]):
        scenario, report = import_trips(trips, files["zones"])
        assert report.days_per_weekday == (2, 1, 0, 0, 0, 1, 0)  # two Mondays, one per file
        assert scenario == whole


def test_bad_files_are_named_before_any_record_is_read(tmp_path, files):
    png = tmp_path / "map.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR" + bytes(64))
    fake = tmp_path / "trips.parquet"
    fake.write_text(TLC_HEADER + "\n")
    other = tmp_path / "other.csv"  # another schema: no drop-off time
    other.write_text("tpep_pickup_datetime,PULocationID,DOLocationID\n")
    cases = [
        ([files["good"], png], str(png), "neither CSV nor Parquet"),
        ([files["good"], fake], str(fake), "Parquet"),
        ([files["good"], other], str(other), "the first file, good.csv, has tpep_dropoff"),
        ([files["good"], str(tmp_path / "*.parq")], str(tmp_path / "*.parq"), "matching"),
        ([files["good"], tmp_path / "none.csv"], str(tmp_path / "none.csv"), "trip-record file"),
    ]
    nested = tmp_path / "nested"
    (nested / "2018").mkdir(parents=True)
    cases.append(([nested], str(nested), "only files in"))
    for trips, source, expected in cases:
        with pytest.raises(ScenarioError, match=expected) as caught:
            import_trips(trips, files["zones"])
        assert caught.value.source == source
    bad_type = tmp_path / "dates.parquet"
    pq.write_table(
        pa.table({"tpep_pickup_datetime": [dt.datetime(2018, 1, 1, 8)],
                  "tpep_dropoff_datetime": [dt.datetime(2018, 1, 1, 9)],
                  "PULocationID": [dt.datetime(2018, 1, 1)], "DOLocationID": [1]}),
        bad_type,
    )  # fmt: skip
    with pytest.raises(ScenarioError, match="PULocationID.*integer, number or text") as caught:
        import_trips([files["good"], bad_type], files["zones"])
    assert caught.value.source == str(bad_type)


def test_progress_is_reported_up_to_every_byte(files):
    calls = []
    import_trips(files["mixed"], files["zones"], progress=lambda *a: calls.append(a))
    records, done, total = calls[-1]
    assert records == len(GOOD_TLC) + len(BAD_TLC)
    assert done == total == files["mixed"].stat().st_size


NUMBER_TEXTS = ["1.", ".5", "+1", "-1", "1e5", "1E5", "1e-5", "inf", "-inf", "nan", "NaN",
                "Infinity", "00.5", "0.1", "2.675", "1e400", "-0", "4.9e-324", "1.5", "7",
                "12345678901234567890123", " 1", "1 ", "0x10", "1_0", "1e", "", " ", "-", ".",
                "1,5", "\u0661", "1d5", "TRUE"]  # fmt: skip
TIME_TEXTS = ["2018-01-01 08:10:00", "2018-01-01T08:10:00", "2018-12-31 23:59:59",
              "2016-02-29 00:00:00", "2017-02-29 00:00:00", "2018-13-01 00:00:00",
              "2018-01-32 00:00:00", "2018-01-01 24:00:00", "2018-01-01 23:60:00",
              "2018-01-01 23:59:60", "0000-01-01 00:00:00", "0001-01-01 00:00:00",
              "9999-12-31 23:59:59", "1899-12-31 12:00:00", "2200-01-01 00:00:00",
              "2018-01-01x08:10:00", "2018-01-01 08:10:0a", "01/01/2018 12:21:05 AM",
              "01/01/2018 12:21:05 PM", "01/01/2018 00:21:05 AM", "01/01/2018 13:21:05 PM",
              "02/30/2018 01:21:05 AM", "01/01/2018 01:21:05 am", "2018-01-01 08:10:00.5",
              "2018-01-01 08:10", "2018-01-01", " 2018-01-01 08:10:00"]  # fmt: skip


@pytest.mark.parametrize("values", [NUMBER_TEXTS, ["1.5", "7", "nan", "1e5", "-0", ".5"]])
def test_vectorised_numbers_and_ids_read_as_float_and_int_do(values):
    number, given, finite = decoders.decode_floats(pa.array(values))
    for k, text in enumerate(values):
        expected = parse_float(text) if present(text) else None
        assert given[k] == present(text), text
        if expected is not None:
            assert (math.isnan(expected) and math.isnan(number[k])) or number[k] == expected
            assert math.copysign(1, number[k]) == math.copysign(1, expected), text
        assert finite[k] == (expected is not None and math.isfinite(expected)), text
    ids, ok = decoders.decode_ints(pa.array(values + ["12", "007", "+3", "3.0"]))
    for k, text in enumerate(values + ["12", "007", "+3", "3.0"]):
        expected = parse_int(text)
        if expected is not None and abs(expected) >= 2**63:
            expected = None  # no zone's id: unknown either way
        assert ok[k] == (expected is not None), text
        assert not ok[k] or ids[k] == expected, text


def test_vectorised_times_read_as_parse_time_does():
    for values in (TIME_TEXTS, TIME_TEXTS[:15], TIME_TEXTS[17:23]):  # mixed, and one form
        times = decoders.decode_times(pa.array(values))
        for k, text in enumerate(values):
            expected = parse_time(text)
            assert times.ok[k] == (expected is not None), text
            if expected is not None:
                micros = (expected - dt.datetime(1970, 1, 1)) // dt.timedelta(microseconds=1)
                assert times.wall[k] == micros, text


def test_a_stray_quote_sets_aside_its_record_and_no_other(tmp_path, files):
    # 1,502 records; the second has a quote that never closes. A lenient CSV reader reads every
    # line after it into one field: 2 records read, 1,500 gone without a reason.
    rows = [
        f"1,2018-01-01 08:{i % 60:02}:00,2018-01-01 09:{i % 60:02}:00,1,1.5,1,2"
        for i in range(1502)
    ]
    rows[1] = '1,2018-01-01 08:01:00,"2018-01-01 09:01:00,1,1.5,1,2'
    trips = tmp_path / "stray.csv"
    trips.write_text("\n".join([TLC_HEADER, *rows]) + "\n")
    scenario, report = import_trips(trips, files["zones"])
    assert report.records == 1502 and report.used == 1501
    assert {reason: n for reason, n in report.bad.items() if n} == {"malformed_row": 1}
    assert report.examples["malformed_row"] == [
        "stray.csv row 3: row = 'a quote left open (a stray quote)'"
    ]
    with pytest.raises(ScenarioError) as error:
        import_trips(trips, files["zones"], strict=True)
    assert error.value.row == 3 and "stray quote" in str(error.value)


def test_the_import_never_writes_over_its_own_input(tmp_path, files):
    city = tmp_path / "city"
    city.mkdir()
    zones = city / "zones.csv"  # the zone table inside the folder to be written
    zones.write_text(files["zones"].read_text())
    before = zones.read_bytes()
    with pytest.raises(ConfigError, match="saving would delete"):
        import_to_folder(files["good"], zones, city)
    assert zones.read_bytes() == before  # untouched, and the rerun still works
    # a hard link to the input inside the folder is the input too
    other = tmp_path / "other"
    other.mkdir()
    os.link(files["good"], other / "demand.csv")
    with pytest.raises(ConfigError, match="saving would delete"):
        import_to_folder(files["good"], files["zones"], other)


def test_saving_refuses_a_symlinked_folder_and_a_subfolder_named_like_ours(tmp_path, files):
    scenario, _ = import_trips(files["good"], files["zones"])
    real = tmp_path / "real"
    save_scenario(scenario, real)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    with pytest.raises(ConfigError, match="symlink"):
        save_scenario(scenario, link)
    odd = tmp_path / "odd"
    (odd / "zones.csv").mkdir(parents=True)
    (odd / "zones.csv" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="saving would delete"):
        save_scenario(scenario, odd)
    assert (odd / "zones.csv" / "notes.txt").read_text() == "mine"
