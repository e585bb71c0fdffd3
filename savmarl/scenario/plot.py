"""A map of a scenario's zones: what ``savmarl scenario plot`` draws.

Zones are drawn as polygons where the scenario folder has a ``zones.geojson``, otherwise as
markers at their centroids, coloured by the trips a day that start in them (the week's mean).
Parking capacity is a circle at each centroid whose area is proportional to the zone's spaces.
matplotlib is imported here only, through its Agg canvas (no pyplot, no global backend).
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.errors import ConfigError
from savmarl.scenario.catalog import find_polygons, load_scenario
from savmarl.scenario.geometry import ZonePolygons, read_polygons
from savmarl.scenario.model import Scenario

MAX_CIRCLE_PT2 = 900.0  # marker area (points^2) of the zone with the most spaces


def plot_scenario(name_or_path: str | os.PathLike[str], out: str | os.PathLike[str]) -> Path:
    """Draw the map of a built-in scenario or scenario folder to the PNG file ``out``."""
    scenario = load_scenario(name_or_path)
    path = find_polygons(name_or_path)
    polygons = read_polygons(path, scenario.zone_ids) if path is not None else None
    return draw_map(scenario, out, polygons)


def draw_map(
    scenario: Scenario, out: str | os.PathLike[str], polygons: ZonePolygons | None = None
) -> Path:
    """Draw ``scenario`` (with optional zone polygons) to the PNG file ``out``, atomically."""
    if Path(out).is_dir():
        raise ConfigError("out", str(out), "the path of a PNG file to write (this is a folder)")
    try:
        from matplotlib import colormaps
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PolyCollection
        from matplotlib.colors import Normalize
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError(
            "plot", "matplotlib is not installed", "matplotlib, a dependency of savmarl"
        ) from None
    from savmarl.io import write_atomic

    per_day = scenario.demand_per_hour.sum(axis=(0, 2)) / 7.0
    norm = Normalize(vmin=0.0, vmax=max(float(per_day.max()), 1e-9))
    cmap = colormaps["YlOrRd"]
    centroids = scenario.centroids_km
    spaces = scenario.parking_spaces.astype(np.float64)

    span = np.ptp(centroids, axis=0).max() if scenario.n_zones > 1 else 1.0
    ratio = (np.ptp(centroids[:, 1]) + 0.1 * span) / (np.ptp(centroids[:, 0]) + 0.1 * span)
    height = float(np.clip(7.0 * ratio, 5.0, 12.0))
    figure = Figure(figsize=(8.0, height), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    if polygons:
        rings, colours = [], []
        for i, zone_id in enumerate(scenario.zone_ids):
            for ring in polygons.get(zone_id, []):
                rings.append(ring)
                colours.append(cmap(norm(per_day[i])))
        axes.add_collection(
            PolyCollection(rings, facecolors=colours, edgecolors="0.35", linewidths=0.5)
        )
        missing = [i for i, z in enumerate(scenario.zone_ids) if z not in polygons]
        if missing:  # zones without an outline still get their centroid marker
            axes.scatter(
                *centroids[missing].T,
                c=per_day[missing],
                cmap=cmap,
                norm=norm,
                s=60,
                marker="s",
                edgecolors="0.35",
            )
    else:
        axes.scatter(
            *centroids.T,
            c=per_day,
            cmap=cmap,
            norm=norm,
            s=220,
            marker="s",
            edgecolors="0.35",
            zorder=2,
        )
    sizes = MAX_CIRCLE_PT2 * spaces / max(float(spaces.max()), 1.0)
    has = spaces > 0
    axes.scatter(
        *centroids[has].T,
        s=sizes[has],
        facecolors="none",
        edgecolors="tab:blue",
        linewidths=1.2,
        zorder=3,
    )
    if (~has).any():
        axes.scatter(
            *centroids[~has].T, marker="x", c="tab:blue", s=25, zorder=3, label="no parking"
        )
    for value in _legend_values(float(spaces.max())):
        axes.scatter(
            [],
            [],
            s=MAX_CIRCLE_PT2 * value / max(float(spaces.max()), 1.0),
            facecolors="none",
            edgecolors="tab:blue",
            label=f"{value:,.0f} spaces",
        )
    axes.legend(
        loc="upper left",
        title="parking",
        frameon=True,
        labelspacing=1.3,
        borderpad=0.9,
        fontsize="small",
    )
    axes.autoscale_view()
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x (km)")
    axes.set_ylabel("y (km)")
    axes.set_title(
        f"{scenario.name}: {scenario.n_zones} zones, {scenario.fleet_size:,} SAVs, "
        f"{int(spaces.sum()):,} parking spaces"
    )
    colourbar = figure.colorbar(
        _mappable(cmap, norm), ax=axes, shrink=0.6, label="trips per day from the zone"
    )
    colourbar.ax.tick_params(labelsize="small")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_atomic(out, buffer.getvalue())


def _legend_values(largest: float) -> list[float]:
    if largest <= 0:
        return []
    values = {round(largest), round(largest / 2), round(largest / 8)}
    return sorted(v for v in values if v > 0)


def _mappable(cmap: Any, norm: Any) -> Any:
    from matplotlib.cm import ScalarMappable

    mappable = ScalarMappable(norm=norm, cmap=cmap)
    mappable.set_array(np.array([]))
    return mappable
