"""Zone outlines: the optional ``zones.geojson`` of a scenario, in the scenario's km frame."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ScenarioError, short
from savmarl.scenario.tables import read_text
from savmarl.validation import is_integer

ZonePolygons = dict[int, list[np.ndarray]]
"""Zone id -> exterior rings, each an (k, 2) array of x, y in km."""


def read_polygons(path: str | os.PathLike[str], zone_ids: Sequence[int]) -> ZonePolygons:
    """Exterior rings by zone id from a ``zones.geojson`` FeatureCollection.

    Each feature needs ``properties.zone_id`` (an integer, or a string of digits) naming a zone
    of the scenario, and a ``Polygon`` or ``MultiPolygon`` geometry in the scenario's km frame.
    Holes are read but not returned: the map draws outlines only.
    """
    path = Path(path)
    source = str(path)
    try:
        data = json.loads(read_text(path, "polygon"))
    except (json.JSONDecodeError, RecursionError) as error:
        raise ScenarioError("geojson", str(error)[:200], "valid JSON", source=source) from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise ScenarioError("type", _get(data, "type"), "'FeatureCollection'", source=source)
    features = data.get("features")
    if not isinstance(features, list):
        raise ScenarioError("features", features, "a list of features", source=source)
    known = set(zone_ids)
    polygons: ZonePolygons = {}
    for k, feature in enumerate(features):
        properties = _get(feature, "properties")
        zone_id = _get(properties, "zone_id")
        if isinstance(zone_id, str) and zone_id.isdigit():
            zone_id = int(zone_id)
        if not is_integer(zone_id) or zone_id not in known:
            raise ScenarioError(
                "properties.zone_id", zone_id, "a zone id listed in zones.csv", source=source, row=k
            )
        if zone_id in polygons:
            raise ScenarioError(
                "properties.zone_id", zone_id, "one feature per zone", source=source, row=k
            )
        polygons[zone_id] = _rings(_get(feature, "geometry"), source, k)
    return polygons


def _get(mapping: Any, key: str) -> Any:
    return mapping.get(key) if isinstance(mapping, dict) else None


def _rings(geometry: Any, source: str, k: int) -> list[np.ndarray]:
    kind = _get(geometry, "type")
    coordinates = _get(geometry, "coordinates")
    if kind == "Polygon":
        polygons = [coordinates]
    elif kind == "MultiPolygon" and isinstance(coordinates, list):
        polygons = coordinates
    else:
        raise ScenarioError(
            "geometry.type", kind, "'Polygon' or 'MultiPolygon'", source=source, row=k
        )
    rings = []
    for polygon in polygons:
        if not isinstance(polygon, list) or not polygon:
            raise ScenarioError(
                "geometry.coordinates", polygon, "a list of rings", source=source, row=k
            )
        for r, ring in enumerate(polygon):
            try:
                points = np.array(ring, dtype=np.float64)
            except (TypeError, ValueError):
                points = np.zeros(0)
            if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3:
                raise ScenarioError(
                    "geometry.coordinates", short(ring, 60), "rings of at least 3 [x, y] points",
                    source=source, row=k,
                )  # fmt: skip
            if not np.isfinite(points).all():
                raise ScenarioError(
                    "geometry.coordinates", "a non-finite coordinate", "finite km coordinates",
                    source=source, row=k,
                )  # fmt: skip
            if r == 0:
                rings.append(points)
    return rings
