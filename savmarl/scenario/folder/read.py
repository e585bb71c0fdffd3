"""Reading a scenario folder: every file-level check, then `Scenario`'s own.

`Scenario` stays the single source of the semantic checks (shapes, signs, the fleet fitting
its spaces). This module adds the file-level ones: missing or unknown keys and columns,
declared units, unreadable or truncated files, unknown zone ids, duplicate or missing rows.
Every problem is raised as one `ScenarioError` whose ``source`` is the file, with the CSV line
number as its ``row`` where the problem sits on one line.
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import savmarl.scenario.tables as tables
from savmarl.errors import ScenarioError
from savmarl.io import MAX_TEXT_BYTES, parse_toml
from savmarl.scenario.folder.layout import (
    ALL_HOURS,
    ARRAY_FORMS,
    CSV_ARRAY_FILES,
    DEFAULT_MAX_PICKUP_MIN,
    DEMAND_COLUMNS,
    DEMAND_CSV,
    DISTANCE_COLUMNS,
    DISTANCE_CSV,
    FORMAT,
    FORMAT_FILES,
    FORMAT_VERSION,
    MANIFEST,
    NEIGHBOUR_COLUMNS,
    NEIGHBOURS,
    NPZ,
    NPZ_ARRAYS,
    OPTIONAL_CSV,
    OPTIONAL_KEYS,
    OPTIONAL_NPZ_ARRAYS,
    POLYGONS,
    REQUIRED_KEYS,
    SCALAR_DEFAULTS,
    TRAVEL_TIME_COLUMNS,
    TRAVEL_TIME_CSV,
    UNITS,
    VALUE_OF_TIME_KEYS,
    ZONE_COLUMNS,
    ZONES,
)
from savmarl.scenario.geometry import read_polygons
from savmarl.scenario.model import (
    HOURS_PER_DAY,
    HOURS_PER_WEEK,
    MAX_ZONES,
    Scenario,
    ValueOfTime,
    first_true,
)

_SAID_DEFAULT: set[str] = set()
"""Manifests already warned about for their missing max_pickup_min."""


def read_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate the scenario folder at ``path`` (or the folder of a ``scenario.toml``).

    This performs every check `savmarl scenario validate` performs, including those of an
    optional ``zones.geojson``.
    """
    folder, manifest_path = _resolve(Path(path))
    for name in FORMAT_FILES:
        _refuse_symlink(folder / name)
    manifest = _read_manifest(manifest_path)
    zones = _read_zones(folder / ZONES)
    if manifest["arrays"] == "npz":
        for name in CSV_ARRAY_FILES:
            _forbid(folder / name, manifest_path, "npz")
        arrays, origins = _read_npz(folder / NPZ, zones.n)
    else:
        _forbid(folder / NPZ, manifest_path, "csv")
        arrays, origins = _read_csv_arrays(folder, zones)
    origins.update(zones.origins())
    scenario = _build(manifest, manifest_path, zones, arrays, origins)
    if (folder / POLYGONS).exists():
        read_polygons(folder / POLYGONS, scenario.zone_ids)
    if (folder / NEIGHBOURS).exists():
        _read_neighbours(folder / NEIGHBOURS, zones.index())
    if "max_pickup_min" not in manifest and str(manifest_path) not in _SAID_DEFAULT:
        _SAID_DEFAULT.add(str(manifest_path))  # once per file, however often it is read
        warnings.warn(
            f"{manifest_path}: no max_pickup_min (a file older than the pick-up radius); "
            f"using the default, {DEFAULT_MAX_PICKUP_MIN} minutes: any distance",
            stacklevel=3,
        )
    return scenario


def _resolve(path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        return path, path / MANIFEST
    if path.is_file() and path.suffix == ".toml":
        return path.parent, path
    raise ScenarioError(
        "path", str(path), f"a scenario folder or its {MANIFEST} file", source=str(path)
    )


def _refuse_symlink(path: Path) -> None:
    """A scenario file must be the folder's own: a link could point anywhere (a key file, a
    device), and an error message quoting its first line would show someone else's data."""
    if path.is_symlink():
        raise ScenarioError(
            "file", "a symbolic link",
            "a regular file in the scenario folder (copy the file in instead of linking it)",
            source=str(path),
        )  # fmt: skip


def _forbid(path: Path, manifest_path: Path, form: str) -> None:
    # A stray file of the other form would be silently ignored; a user editing it would be misled.
    if path.exists():
        raise ScenarioError(
            "arrays",
            form,
            f"no {path.name} beside a manifest that says arrays = {form!r} (delete the file, "
            "or set arrays to the form you use)",
            source=str(manifest_path),
        )


def _read_manifest(path: Path) -> dict[str, Any]:
    source = str(path)
    try:
        manifest = parse_toml(tables.read_text(path, "manifest", MAX_TEXT_BYTES), source)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError("toml", str(error), "valid TOML", source=source) from None
    # unknown keys first: a misspelt key is also a missing one, and the typo is the news
    unknown = sorted(set(manifest) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise ScenarioError(
            unknown[0],
            manifest[unknown[0]],
            "no such key: known keys are " + ", ".join(REQUIRED_KEYS + OPTIONAL_KEYS),
            source=source,
        )
    missing = [key for key in REQUIRED_KEYS if key not in manifest]
    if missing:
        raise ScenarioError(
            missing[0], None, "this key in the manifest (it is missing)", source=source
        )
    if manifest["format"] != FORMAT:
        raise ScenarioError("format", manifest["format"], repr(FORMAT), source=source)
    version = manifest["format_version"]
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise ScenarioError(
            "format_version", version, f"{FORMAT_VERSION} (the version this savmarl reads)",
            source=source,
        )  # fmt: skip
    if manifest["arrays"] not in ARRAY_FORMS:
        raise ScenarioError("arrays", manifest["arrays"], "'npz' or 'csv'", source=source)
    _check_table(manifest, "units", tuple(UNITS), source)
    for key, unit in UNITS.items():
        if manifest["units"][key] != unit:
            raise ScenarioError(
                f"units.{key}",
                manifest["units"][key],
                f"{unit!r}: savmarl scenarios are in minutes, km and USD, and units must be "
                "consistent; convert the values rather than the declaration",
                source=source,
            )
    _check_table(manifest, "value_of_time", VALUE_OF_TIME_KEYS, source)
    return manifest


def _check_table(manifest: dict[str, Any], key: str, keys: tuple[str, ...], source: str) -> None:
    table = manifest[key]
    if not isinstance(table, dict):
        raise ScenarioError(key, table, f"a table with keys {', '.join(keys)}", source=source)
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise ScenarioError(
            f"{key}.{unknown[0]}",
            table[unknown[0]],
            f"no such key: known keys are {', '.join(keys)}",
            source=source,
        )
    missing = [k for k in keys if k not in table]
    if missing:
        raise ScenarioError(f"{key}.{missing[0]}", None, "this key (it is missing)", source=source)


@dataclass
class _Zones:
    """zones.csv, parsed, with each zone's line number for error messages."""

    source: str
    ids: list[int]
    names: list[str]
    centroids: np.ndarray
    spaces: np.ndarray
    fees: np.ndarray
    initial: np.ndarray
    lines: list[int]

    @property
    def n(self) -> int:
        return len(self.ids)

    def index(self) -> dict[int, int]:
        return {zone_id: i for i, zone_id in enumerate(self.ids)}

    def origins(self) -> dict[str, _Origin]:
        line = lambda index: self.lines[index[0]]  # noqa: E731
        zone = lambda column: _Origin(self.source, column, line)  # noqa: E731
        xy = lambda index: ("x_km", "y_km")[index[1]] if len(index) > 1 else "x_km, y_km"  # noqa: E731
        return {
            "zone_ids": zone("id"),
            "zone_names": zone("name"),
            "centroids_km": _Origin(self.source, xy, line),
            "parking_spaces": zone("parking_spaces"),
            "parking_fee_per_hour": zone("parking_fee_per_hour"),
            "initial_vehicles": zone("initial_vehicles"),
        }


def _read_zones(path: Path) -> _Zones:
    source = str(path)
    ids: list[int] = []
    names: list[str] = []
    numbers: list[list[float]] = []
    lines: list[int] = []
    seen: dict[int, int] = {}
    for line, row in tables.csv_rows(path, ZONE_COLUMNS, limit=MAX_TEXT_BYTES):
        if len(ids) == MAX_ZONES:  # refuse before the arrays of this many zones are allocated
            raise ScenarioError(
                "id", f"more than {MAX_ZONES} zones",
                f"at most {MAX_ZONES} zone rows (the documented limit, docs/reliability.md)",
                source=source, row=line,
            )  # fmt: skip
        zone_id = tables.zone_id(row["id"], "id", source, line)
        tables.check_new_zone_id(zone_id, seen, source, line)
        ids.append(zone_id)
        names.append(row["name"])
        numbers.append(
            [
                tables.number(row["x_km"], "x_km", source, line),
                tables.number(row["y_km"], "y_km", source, line),
                tables.count(row["parking_spaces"], "parking_spaces", source, line),
                tables.number(row["parking_fee_per_hour"], "parking_fee_per_hour", source, line),
                tables.count(row["initial_vehicles"], "initial_vehicles", source, line),
            ]
        )
        lines.append(line)
    if not ids:
        raise ScenarioError("id", "no zones", "at least one zone row", source=source)
    table = np.array(numbers, dtype=np.float64)
    return _Zones(source, ids, names, table[:, :2], table[:, 2], table[:, 3], table[:, 4], lines)


def read_neighbours(path: str | os.PathLike[str]) -> tuple[tuple[int, int], ...]:
    """The neighbour graph of the scenario folder at ``path`` (or of its ``scenario.toml``), as
    sorted pairs of zone indices (``0 .. n-1``, the order of ``zones.csv``); empty where the
    folder has no ``neighbours.csv``. The folder's zones are read and checked too."""
    folder, _ = _resolve(Path(path))
    _refuse_symlink(folder / NEIGHBOURS)
    if not (folder / NEIGHBOURS).exists():
        return ()
    return _read_neighbours(folder / NEIGHBOURS, _read_zones(folder / ZONES).index())


def _read_neighbours(path: Path, index: dict[int, int]) -> tuple[tuple[int, int], ...]:
    """``neighbours.csv``: one row per directed edge between known zones, none twice."""
    source = str(path)
    seen: dict[tuple[int, int], int] = {}
    for line, row in tables.csv_rows(path, NEIGHBOUR_COLUMNS, limit=MAX_TEXT_BYTES):
        o = _known(row["origin_id"], "origin_id", index, source, line)
        d = _known(row["destination_id"], "destination_id", index, source, line)
        if (o, d) in seen:
            raise ScenarioError(
                "destination_id", row["destination_id"],
                f"one row per zone pair (this pair is also on line {seen[(o, d)]})",
                source=source, row=line,
            )  # fmt: skip
        seen[(o, d)] = line
    return tuple(sorted(seen))


def _hour(text: str, column: str, limit: int, source: str, line: int) -> int | None:
    """An hour index in 0..limit-1, or None for ``*`` (every hour)."""
    text = text.strip()
    if text == ALL_HOURS:
        return None
    try:
        hour = int(text)
    except ValueError:
        hour = -1
    if not 0 <= hour < limit:
        what = "hour of week 0..167 (0 = Monday 00:00)" if limit == HOURS_PER_WEEK else "hour 0..23"
        raise ScenarioError(column, text, f"an integer {what} or '*'", source=source, row=line)
    return hour


class _HourlyLines:
    """Where each entry of an hourly array came from, kept sparsely: the CSV line of the row
    for one hour, else of the ``*`` row, else none (0)."""

    def __init__(self) -> None:
        self.single: dict[tuple[int, int, int], int] = {}
        self.every: dict[tuple[int, int], int] = {}

    def __call__(self, index: tuple[int, ...]) -> int | None:
        if len(index) != 3:
            return None
        hour, o, d = (int(i) for i in index)
        return self.single.get((hour, o, d)) or self.every.get((o, d)) or None


def _read_hourly(
    path: Path, columns: tuple[str, ...], hours: int, index: dict[int, int], default: float
) -> tuple[np.ndarray, _HourlyLines, np.ndarray]:
    """An (hours, n, n) array from a long CSV, where each entry came from, and which entries a
    row set (boolean, same shape).

    A ``*`` row sets a pair for every hour; a row for one hour overrides it. The rows are
    collected first and the array is allocated once (its size is bounded by `MAX_ZONES`).
    """
    source = str(path)
    hour_col, value_col = columns[0], columns[3]
    n = len(index)
    every: dict[tuple[int, int], tuple[int, float]] = {}
    single: list[tuple[int, int, int, float, int]] = []
    seen: dict[tuple[int | None, int, int], int] = {}
    for line, row in tables.csv_rows(path, columns):
        hour = _hour(row[hour_col], hour_col, hours, source, line)
        o = _known(row["origin_id"], "origin_id", index, source, line)
        d = _known(row["destination_id"], "destination_id", index, source, line)
        value = tables.number(row[value_col], value_col, source, line)
        key = (hour, o, d)
        if key in seen:
            raise ScenarioError(
                value_col,
                row[value_col],
                f"one row per hour and zone pair (this pair and hour is also on line {seen[key]})",
                source=source,
                row=line,
            )
        seen[key] = line
        if hour is None:
            every[(o, d)] = (line, value)
        else:
            single.append((hour, o, d, value, line))
    values = np.full((hours, n, n), default)
    covered = np.zeros((hours, n, n), bool)
    lines = _HourlyLines()
    for (o, d), (line, value) in every.items():
        values[:, o, d] = value
        covered[:, o, d] = True
        lines.every[(o, d)] = line
    for hour, o, d, value, line in single:
        values[hour, o, d] = value
        covered[hour, o, d] = True
        lines.single[(hour, o, d)] = line
    return values, lines, covered


def _known(text: str, column: str, index: dict[int, int], source: str, line: int) -> int:
    zone_id = tables.zone_id(text, column, source, line)
    if zone_id not in index:
        raise ScenarioError(
            column, zone_id, f"a zone id listed in {ZONES}", source=source, row=line
        )
    return index[zone_id]


def _read_csv_arrays(
    folder: Path, zones: _Zones
) -> tuple[dict[str, np.ndarray], dict[str, _Origin]]:
    index = zones.index()
    ids = zones.ids
    # the small tables first, so that a folder missing rows fails before demand is allocated
    travel, travel_lines, travel_covered = _read_hourly(
        folder / TRAVEL_TIME_CSV, TRAVEL_TIME_COLUMNS, HOURS_PER_DAY, index, math.nan
    )
    missing = first_true(~travel_covered)
    if missing is not None:
        h, i, j = missing
        raise ScenarioError(
            "minutes",
            f"no row for hour {h} from zone {ids[i]} to zone {ids[j]}",
            "a travel time for every hour of day and zone pair, the diagonal included (a '*' "
            "row covers all 24 hours)",
            source=str(folder / TRAVEL_TIME_CSV),
        )
    del travel_covered
    distance, distance_lines = _read_distance(folder / DISTANCE_CSV, index, ids)
    demand, demand_lines, _ = _read_hourly(
        folder / DEMAND_CSV, DEMAND_COLUMNS, HOURS_PER_WEEK, index, 0.0
    )
    arrays = {"travel_time_min": travel, "distance_km": distance, "demand_per_hour": demand}
    origins = {
        "demand_per_hour": _Origin(str(folder / DEMAND_CSV), "trips_per_hour", demand_lines),
        "travel_time_min": _Origin(str(folder / TRAVEL_TIME_CSV), "minutes", travel_lines),
        "distance_km": _Origin(str(folder / DISTANCE_CSV), "km", _lookup(distance_lines)),
    }
    for name, (file_name, columns) in OPTIONAL_CSV.items():
        path = folder / file_name
        if not path.exists():
            continue  # the scenario has no such array: the field's default
        every_pair = name == "empty_travel_time_min"  # fares: an omitted row means no fare
        values, lines, covered = _read_hourly(
            path, columns, HOURS_PER_DAY, index, math.nan if every_pair else 0.0
        )
        missing = first_true(~covered) if every_pair else None
        if missing is not None:
            h, i, j = missing
            raise ScenarioError(
                columns[3],
                f"no row for hour {h} from zone {ids[i]} to zone {ids[j]}",
                "a time for every hour of day and zone pair, the diagonal included (a '*' row "
                "covers all 24 hours)",
                source=str(path),
            )
        arrays[name] = values
        origins[name] = _Origin(str(path), columns[3], lines)
    return arrays, origins


def _read_distance(
    path: Path, index: dict[int, int], ids: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    source = str(path)
    n = len(index)
    values = np.full((n, n), math.nan)
    lines = np.zeros((n, n), np.int64)
    for line, row in tables.csv_rows(path, DISTANCE_COLUMNS):
        o = _known(row["origin_id"], "origin_id", index, source, line)
        d = _known(row["destination_id"], "destination_id", index, source, line)
        if lines[o, d]:
            raise ScenarioError(
                "km", row["km"], f"one row per zone pair (also on line {lines[o, d]})",
                source=source, row=line,
            )  # fmt: skip
        values[o, d] = tables.number(row["km"], "km", source, line)
        lines[o, d] = line
    missing = first_true(lines == 0)
    if missing is not None:
        i, j = missing
        raise ScenarioError(
            "km",
            f"no row from zone {ids[i]} to zone {ids[j]}",
            "a distance for every zone pair, the diagonal included",
            source=source,
        )
    return values, lines


def _lookup(lines: np.ndarray) -> Callable[[tuple[int, ...]], int | None]:
    return lambda index: int(lines[index]) if len(index) == lines.ndim else None


# -------------------------------------------------------------------------------------- npz
def _npz_shapes(n: int) -> dict[str, tuple[int, ...]]:
    return {
        "travel_time_min": (HOURS_PER_DAY, n, n),
        "distance_km": (n, n),
        "demand_per_hour": (HOURS_PER_WEEK, n, n),
        "fare_per_trip": (HOURS_PER_DAY, n, n),
        "empty_travel_time_min": (HOURS_PER_DAY, n, n),
    }


def _check_npz_headers(path: Path, n: int) -> None:
    """Each member's declared shape and dtype, read from its header before any data is.

    A few bytes of header can declare an array of petabytes; numpy would try to allocate it.
    """
    source = str(path)
    expected = _npz_shapes(n)
    with zipfile.ZipFile(path) as archive:
        for member in archive.infolist():
            name = member.filename.removesuffix(".npy")
            if name not in expected:
                continue  # reported as an unknown array below
            with archive.open(member) as handle:
                version = np.lib.format.read_magic(handle)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
                else:
                    raise ValueError(f"unsupported .npy format version {version}")
            if dtype.kind not in "fiu":
                raise ScenarioError(
                    name, f"an array of dtype {dtype}", "a real numeric array", source=source
                )
            if tuple(shape) != expected[name]:
                raise ScenarioError(
                    name, f"array of shape {tuple(shape)}",
                    f"shape {expected[name]} ({n} zones in {ZONES})", source=source,
                )  # fmt: skip


def _read_npz(path: Path, n: int) -> tuple[dict[str, np.ndarray], dict[str, _Origin]]:
    source = str(path)
    if not path.is_file():
        raise ScenarioError("file", source, f"the array file {NPZ}", source=source)
    arrays: dict[str, np.ndarray] = {}
    try:
        if zipfile.is_zipfile(path):
            _check_npz_headers(path, n)
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ScenarioError(
                "arrays", "a single .npy array", f"an .npz archive of {', '.join(NPZ_ARRAYS)}",
                source=source,
            )  # fmt: skip
        with loaded as archive:
            names = list(archive.files)
            for name in names:
                if name not in NPZ_ARRAYS + OPTIONAL_NPZ_ARRAYS:
                    raise ScenarioError(
                        name, "an unknown array",
                        "only " + ", ".join(NPZ_ARRAYS) + " and optionally "
                        + ", ".join(OPTIONAL_NPZ_ARRAYS), source=source,
                    )  # fmt: skip
            for name in NPZ_ARRAYS:
                if name not in names:
                    raise ScenarioError(name, "a missing array", "this array", source=source)
                arrays[name] = archive[name]
            for name in OPTIONAL_NPZ_ARRAYS:
                if name in names:
                    arrays[name] = archive[name]
    except ScenarioError:
        raise
    except Exception as error:
        # A damaged archive fails inside zipfile, zlib or numpy's format parser with any of a
        # dozen exception types; to the user they all mean the same thing.
        raise ScenarioError(
            "arrays",
            f"an unreadable archive ({type(error).__name__}: {error})",
            "an intact .npz file written by numpy or savmarl (is it truncated?)",
            source=source,
        ) from None
    for name, array in arrays.items():
        if array.dtype.kind not in "fiu":
            raise ScenarioError(
                name, f"an array of dtype {array.dtype}", "a real numeric array", source=source
            )
        arrays[name] = array.astype(np.float64)
    origins = {name: _Origin(source, name, lambda index: index) for name in arrays}
    return arrays, origins


# -------------------------------------------------------------------------------------- build
@dataclass(frozen=True)
class _Origin:
    """Where a `Scenario` field came from: the file, the name it has there, and a map from an
    array index to the row to report (a CSV line, or the index itself for npz arrays)."""

    source: str
    column: Any  # a name, or a function of the index giving one
    row: Any  # a function of the index tuple

    def relocate(self, error: ScenarioError) -> ScenarioError:
        index = error.row if isinstance(error.row, tuple) else (error.row,)
        if error.row is None:
            row, column = None, self.column if isinstance(self.column, str) else None
        else:
            row = self.row(index)
            column = self.column if isinstance(self.column, str) else self.column(index)
        field = error.field if column is None or column == error.field else column
        return ScenarioError(field, error.value, error.expected, source=self.source, row=row)


def _build(
    manifest: dict[str, Any],
    manifest_path: Path,
    zones: _Zones,
    arrays: dict[str, np.ndarray],
    origins: dict[str, _Origin],
) -> Scenario:
    source = str(manifest_path)
    vot = manifest["value_of_time"]
    try:
        value_of_time = ValueOfTime(vot["distribution"], vot["median"], vot["sigma"])
    except ScenarioError as error:
        raise ScenarioError(
            error.field, error.value, error.expected, source=source, row=error.row
        ) from None
    try:
        return Scenario(
            name=manifest["name"],
            zone_ids=tuple(zones.ids),
            zone_names=tuple(zones.names),
            centroids_km=zones.centroids,
            travel_time_min=arrays["travel_time_min"],
            distance_km=arrays["distance_km"],
            demand_per_hour=arrays["demand_per_hour"],
            parking_spaces=zones.spaces,
            parking_fee_per_hour=zones.fees,
            fleet_size=manifest["fleet_size"],
            initial_vehicles=zones.initial,
            value_of_time=value_of_time,
            energy_cost_per_km=manifest["energy_cost_per_km"],
            max_wait_min=manifest["max_wait_min"],
            max_pickup_min=manifest.get("max_pickup_min", DEFAULT_MAX_PICKUP_MIN),
            description=manifest.get("description", ""),
            version=manifest.get("version", ""),
            # the optional fields, only where the folder has them: without, the defaults
            **{name: arrays[name] for name in OPTIONAL_NPZ_ARRAYS if name in arrays},
            **{key: manifest[key] for key in SCALAR_DEFAULTS if key in manifest},
        )
    except ScenarioError as error:
        origin = origins.get(error.field)
        if origin is None:  # a manifest field: name, fleet_size, costs, description
            raise ScenarioError(
                error.field, error.value, error.expected, source=source, row=error.row
            ) from None
        raise origin.relocate(error) from None
