"""Writing a scenario folder: the manifest, zones.csv, and the arrays as npz or long CSV files.

The folder is built beside its target and swapped in whole (`savmarl.io.atomic_folder`), so a
failed save leaves nothing half-written. Saving the same scenario gives the same bytes.
"""

from __future__ import annotations

import csv
import json
import os
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ConfigError, ScenarioError
from savmarl.io import atomic_folder
from savmarl.scenario.folder.layout import (
    ALL_HOURS,
    ARRAY_FORMS,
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
    OPTIONAL_CSV,
    OPTIONAL_NPZ_ARRAYS,
    POLYGONS,
    SCALAR_DEFAULTS,
    TRAVEL_TIME_COLUMNS,
    TRAVEL_TIME_CSV,
    UNITS,
    ZONE_COLUMNS,
    ZONES,
)
from savmarl.scenario.model import Scenario

# A fixed timestamp for archive members, so that saving the same scenario gives the same bytes.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def save_scenario(
    scenario: Scenario,
    path: str | os.PathLike[str],
    *,
    arrays: str = "npz",
    polygons: Mapping[int, Sequence[np.ndarray]] | None = None,
    extra_files: Mapping[str, str] | None = None,
    keep: Sequence[str | os.PathLike[str]] = (),
    compresslevel: int = 9,
    neighbours: Sequence[tuple[int, int]] | None = None,
) -> Path:
    """Write ``scenario`` as a scenario folder at ``path``; reading it back gives an equal one.

    ``arrays`` is ``"npz"`` (compact; float arrays that are exactly float32 are stored so) or
    ``"csv"`` (long CSV files a person can read and edit). ``polygons`` (zone id -> rings in
    km) are written as ``zones.geojson``; ``neighbours`` (pairs of zone indices) as
    ``neighbours.csv``; ``extra_files`` (name -> text), such as a SOURCE.md, are written
    alongside. The optional arrays (fares, empty-leg times) are written where the scenario has
    them, and the optional scalars where they differ from their defaults. ``compresslevel`` is
    the zlib level of ``arrays.npz``: 9, the default, gives the smallest file, 1 the fastest
    write (a city's demand compresses some 60 times faster); the arrays read back the same
    from either.

    The folder is built beside ``path`` and moved into place, so a failed save leaves nothing
    half-written. An existing folder is replaced only when it holds nothing but scenario files
    (and the named extra files), each a plain file, and none of the files in ``keep`` (say,
    the inputs the scenario was built from): replacing the folder would delete them. A
    symlink is never replaced.
    """
    if arrays not in ARRAY_FORMS:
        raise ConfigError("arrays", arrays, "'npz' or 'csv'")
    if isinstance(compresslevel, bool) or compresslevel not in range(10):
        raise ConfigError("compresslevel", compresslevel, "an integer 0..9")
    if not isinstance(scenario, Scenario):
        raise ConfigError("scenario", scenario, "a Scenario")
    extra = dict(extra_files or {})
    for name in extra:
        if name in FORMAT_FILES or Path(name).name != name or name.startswith("."):
            raise ConfigError("extra_files", name, "a plain file name that is not a scenario file")
    edges = _neighbour_rows(scenario, neighbours) if neighbours is not None else None
    target = Path(path)
    replaceable = FORMAT_FILES | set(extra)
    with atomic_folder(target, replaceable=replaceable, keep=keep, what="scenario") as folder:
        _write_folder(scenario, folder, arrays, polygons, compresslevel)
        if edges is not None:
            _write_csv(folder / NEIGHBOURS, NEIGHBOUR_COLUMNS, edges)
        for name, text in extra.items():
            (folder / name).write_text(text, encoding="utf-8", newline="\n")
    return target


def _write_folder(
    scenario: Scenario,
    folder: Path,
    arrays: str,
    polygons: Mapping[int, Sequence[np.ndarray]] | None,
    compresslevel: int,
) -> None:
    (folder / MANIFEST).write_text(_manifest_text(scenario, arrays), encoding="utf-8")
    _write_csv(folder / ZONES, ZONE_COLUMNS, _zone_rows(scenario), quote=True)
    optional = {
        name: getattr(scenario, name)
        for name in OPTIONAL_NPZ_ARRAYS
        if getattr(scenario, name, None) is not None
    }
    if arrays == "npz":
        _write_npz(
            folder / NPZ,
            {
                "travel_time_min": scenario.travel_time_min,
                "distance_km": scenario.distance_km,
                "demand_per_hour": scenario.demand_per_hour,
                **optional,
            },
            compresslevel,
        )
    else:
        ids = scenario.zone_ids
        _write_csv(folder / DEMAND_CSV, DEMAND_COLUMNS, _hourly_rows(scenario.demand_per_hour, ids))
        _write_csv(
            folder / TRAVEL_TIME_CSV,
            TRAVEL_TIME_COLUMNS,
            _hourly_rows(scenario.travel_time_min, ids, keep_zero=True),
        )
        _write_csv(
            folder / DISTANCE_CSV,
            DISTANCE_COLUMNS,
            (
                (ids[i], ids[j], float(scenario.distance_km[i, j]))
                for i in range(len(ids))
                for j in range(len(ids))
            ),
        )
        for name, values in optional.items():
            file_name, columns = OPTIONAL_CSV[name]
            # fares: a zero fare is an omitted row; empty-leg times: every pair, every hour
            keep_zero = name == "empty_travel_time_min"
            _write_csv(folder / file_name, columns, _hourly_rows(values, ids, keep_zero=keep_zero))
    if polygons:
        (folder / POLYGONS).write_text(_geojson_text(polygons, scenario), encoding="utf-8")


def _neighbour_rows(
    scenario: Scenario, neighbours: Sequence[tuple[int, int]]
) -> list[tuple[int, int]]:
    """The neighbour pairs (zone indices) as sorted rows of zone ids; checked before writing."""
    n = scenario.n_zones
    rows = set()
    for k, pair in enumerate(neighbours):
        try:
            i, j = (int(v) for v in pair)
            ok = all(float(v) == int(v) for v in pair) and 0 <= i < n and 0 <= j < n
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(f"neighbours[{k}]", pair, f"a pair of zone indices in 0..{n - 1}")
        rows.add((i, j))
    ids = scenario.zone_ids
    return [(ids[i], ids[j]) for i, j in sorted(rows)]


def _write_csv(path: Path, columns: tuple[str, ...], rows: Any, *, quote: bool = False) -> None:
    # Floats are written with repr, which reads back to the identical float. ``quote`` quotes
    # every string (zone names), so leading spaces and commas in a name survive.
    quoting = csv.QUOTE_NONNUMERIC if quote else csv.QUOTE_MINIMAL
    try:
        with open(path, "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f, quoting=quoting, lineterminator="\n")
            f.write(",".join(columns) + "\n")
            writer.writerows(rows)
    except UnicodeEncodeError as error:
        raise ScenarioError(
            "zone_names", error.object[error.start : error.end], "text that UTF-8 can encode"
        ) from None


def _zone_rows(scenario: Scenario) -> Iterator[tuple[Any, ...]]:
    for i, zone_id in enumerate(scenario.zone_ids):
        yield (
            zone_id,
            scenario.zone_names[i],
            float(scenario.centroids_km[i, 0]),
            float(scenario.centroids_km[i, 1]),
            int(scenario.parking_spaces[i]),
            float(scenario.parking_fee_per_hour[i]),
            int(scenario.initial_vehicles[i]),
        )


def _hourly_rows(
    values: np.ndarray, ids: tuple[int, ...], *, keep_zero: bool = False
) -> Iterator[tuple[Any, ...]]:
    """``*`` rows for pairs that are the same every hour, then hour rows for the others.

    Demand rows that are 0 are left out (an omitted demand row means 0).
    """
    n = len(ids)
    constant = (values == values[:1]).all(axis=0)
    for i in range(n):
        for j in range(n):
            if constant[i, j] and (keep_zero or values[0, i, j] != 0):
                yield ALL_HOURS, ids[i], ids[j], float(values[0, i, j])
    for h in range(values.shape[0]):
        for i, j in np.argwhere(~constant & ((values[h] != 0) | keep_zero)):
            yield h, ids[i], ids[j], float(values[h, i, j])


def _write_npz(path: Path, arrays: Mapping[str, np.ndarray], compresslevel: int) -> None:
    """An npz archive numpy's ``np.load`` reads, with the same bytes for the same arrays (and
    the same ``compresslevel``)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(arrays):
            array = np.ascontiguousarray(_compact(np.asarray(arrays[name])))
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            info._compresslevel = compresslevel  # what writestr sets; ZipFile.open reads it
            # streamed into the member, 16 MiB at a time: no copy of a city's demand in memory;
            # zlib's output does not depend on how its input is cut, so the bytes are those of
            # one write of the whole array
            big = array.nbytes * 1.05 > zipfile.ZIP64_LIMIT  # as writestr decides it
            with archive.open(info, "w", force_zip64=big) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


_COMPACT_ROWS = 1 << 20
"""Entries compared at a time when checking an array for float32."""


def _compact(array: np.ndarray) -> np.ndarray:
    """The array as float32 where that loses nothing, so a float32-rounded scenario (such as
    manhattan61) is stored at half the size and still reads back exactly."""
    if array.dtype == np.float64:
        flat = array.reshape(-1)
        for start in range(0, len(flat), _COMPACT_ROWS):  # a slice at a time: no full copy
            part = flat[start : start + _COMPACT_ROWS]
            if not np.array_equal(part.astype(np.float32).astype(np.float64), part):
                return array
        return array.astype(np.float32)
    return array


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # repr reads back exactly; inf and nan are TOML too
    if isinstance(value, str):
        out = []
        for char in value:
            if char in '"\\':
                out.append("\\" + char)
            elif char == "\n":
                out.append("\\n")
            elif char == "\t":
                out.append("\\t")
            elif ord(char) < 0x20 or ord(char) == 0x7F:
                out.append(f"\\u{ord(char):04x}")
            else:
                out.append(char)
        return '"' + "".join(out) + '"'
    raise TypeError(f"no TOML form for {value!r}")  # unreachable for a validated Scenario


def _manifest_text(scenario: Scenario, arrays: str) -> str:
    top = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": scenario.name,
        "description": scenario.description,
        **({"version": scenario.version} if scenario.version else {}),  # unversioned: as before
        "arrays": arrays,
        "fleet_size": scenario.fleet_size,
        "energy_cost_per_km": scenario.energy_cost_per_km,
        "max_wait_min": scenario.max_wait_min,
        "max_pickup_min": scenario.max_pickup_min,
        # the optional scalars only where they differ from their defaults: as before otherwise
        **{
            key: getattr(scenario, key)
            for key, default in SCALAR_DEFAULTS.items()
            if getattr(scenario, key, default) != default
        },
    }
    vot = scenario.value_of_time
    tables = {
        "units": UNITS,
        "value_of_time": {
            "distribution": vot.distribution,
            "median": vot.median,
            "sigma": vot.sigma,
        },
    }
    lines = [f"{key} = {_toml_value(value)}" for key, value in top.items()]
    for name, table in tables.items():
        lines += ["", f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    try:
        text = "\n".join(lines) + "\n"
        text.encode("utf-8")
    except UnicodeEncodeError as error:
        raise ScenarioError(
            "name or description", error.object[error.start : error.end],
            "text that UTF-8 can encode",
        ) from None  # fmt: skip
    return text


def _geojson_text(polygons: Mapping[int, Sequence[np.ndarray]], scenario: Scenario) -> str:
    names = dict(zip(scenario.zone_ids, scenario.zone_names, strict=True))
    features = []
    for zone_id in scenario.zone_ids:
        if zone_id not in polygons:
            continue
        rings = [[[float(x), float(y)] for x, y in np.asarray(ring)] for ring in polygons[zone_id]]
        features.append(
            {
                "type": "Feature",
                "properties": {"zone_id": zone_id, "zone_name": names[zone_id]},
                "geometry": {"type": "MultiPolygon", "coordinates": [[ring] for ring in rings]},
            }
        )
    unknown = sorted(set(polygons) - set(scenario.zone_ids))
    if unknown:
        raise ScenarioError("polygons", unknown[0], "zone ids of the scenario")
    return json.dumps({"type": "FeatureCollection", "features": features}, separators=(",", ":"))
