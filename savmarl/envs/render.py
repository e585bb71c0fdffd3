"""Pictures of the city drawn from simulator state only: zones, vehicles by state, waiting clients.

matplotlib is imported here and nowhere in the core, and only when something is rendered.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from savmarl.io import atomic_output
from savmarl.scenario import DAY_NAMES, HOURS_PER_DAY, Scenario
from savmarl.sim import HourMetrics, Simulator
from savmarl.sim.state import STATE_NAMES

STATE_COLOURS = ("#4c72b0", "#dd8452", "#8172b3", "#c44e52", "#55a868")
WAITING_COLOUR = "#d62728"
MOVE_COLOUR = "#333333"


def clock_label(sim: Simulator) -> str:
    """The day and clock time (``"Mon 19:06"``) at which the simulator's coming step starts."""
    day, hour = divmod(int(sim.hour_of_week), HOURS_PER_DAY)
    minute = int(sim.time_min % 60)  # steps divide the hour, so every step starts in it
    return f"{DAY_NAMES[day]} {hour:02d}:{minute:02d}"


class Renderer:
    """Draws a `Simulator`'s state; ``mode`` is ``"rgb_array"`` (returns pixels) or ``"human"``."""

    def __init__(self, scenario: Scenario, mode: str = "rgb_array", size_px: int = 640) -> None:
        import matplotlib

        if mode == "rgb_array":
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.scenario = scenario
        self.mode = mode
        self._plt = plt
        self.figure = plt.figure(figsize=(size_px / 100, size_px / 100), dpi=100)
        self.axes = self.figure.add_axes((0.02, 0.08, 0.96, 0.84))
        self._caption = self.figure.text(0.5, 0.02, "", ha="center", fontsize=8)
        centroids = scenario.centroids_km
        span = np.ptp(centroids, axis=0).max() if scenario.n_zones > 1 else 1.0
        self._offsets = 0.035 * span * np.stack(
            [np.cos(np.linspace(0, 2 * np.pi, len(STATE_NAMES), endpoint=False)),
             np.sin(np.linspace(0, 2 * np.pi, len(STATE_NAMES), endpoint=False))], axis=1,
        )  # fmt: skip
        self._margin = 0.12 * span + 1.0
        self._scale = 900.0 / max(scenario.fleet_size / scenario.n_zones, 1.0)
        from matplotlib.lines import Line2D

        self._legend = [
            Line2D([], [], marker="o", linestyle="", color=colour, label=name)
            for name, colour in zip(STATE_NAMES, STATE_COLOURS, strict=True)
        ] + [Line2D([], [], marker="x", linestyle="", color=WAITING_COLOUR, label="waiting")]

    def draw(
        self,
        sim: Simulator,
        metrics: HourMetrics | None = None,
        moves: np.ndarray | None = None,
        caption: str | None = None,
    ) -> np.ndarray | None:
        """Draw the current state; pixels (H, W, 3) uint8 in ``rgb_array`` mode.

        ``moves``: (n, n) vehicles sent from zone i to zone j in the last step, drawn as arrows
        between the centroids, their width by count. ``caption``: a line under the map (the
        run's KPIs so far)."""
        ax = self.axes
        ax.clear()
        scenario = self.scenario
        xy = scenario.centroids_km
        if moves is not None:
            self._arrows(xy, moves)
        spaces = scenario.parking_spaces
        ax.scatter(xy[:, 0], xy[:, 1], s=40 + 400 * spaces / max(spaces.max(), 1),
                   facecolors="none", edgecolors="#999999", linewidths=1.0)  # fmt: skip
        counts = sim.vehicles_per_zone_and_state()
        for state in range(len(STATE_NAMES)):
            points = xy + self._offsets[state]
            ax.scatter(points[:, 0], points[:, 1], s=self._scale * counts[:, state] / 10,
                       color=STATE_COLOURS[state], alpha=0.85)  # fmt: skip
        waiting = sim.waiting_per_zone()
        ax.scatter(xy[:, 0], xy[:, 1], s=4 * waiting, marker="x", color=WAITING_COLOUR)
        low, high = xy.min(axis=0) - self._margin, xy.max(axis=0) + self._margin
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(handles=self._legend, loc="lower left", fontsize=7, framealpha=0.8)
        title = f"{scenario.name}  {clock_label(sim)}  waiting {int(waiting.sum())}"
        if metrics is not None:
            title += f"  served {metrics.served}  reward {metrics.paper_reward:.2f}"
        ax.set_title(title, fontsize=9)
        if caption is not None:
            self._caption.set_text(caption)
        self.figure.canvas.draw()
        if self.mode == "human":
            self._plt.pause(0.001)
            return None
        pixels = np.asarray(self.figure.canvas.buffer_rgba())
        return pixels[:, :, :3].copy()

    def _arrows(self, xy: np.ndarray, moves: np.ndarray) -> None:
        sources, targets = np.nonzero(moves)
        keep = sources != targets
        sources, targets = sources[keep], targets[keep]
        if not len(sources):
            return
        counts = moves[sources, targets].astype(float)
        widths = 0.3 + 2.7 * counts / counts.max()  # the edges, in points: width by count
        start, delta = xy[sources], xy[targets] - xy[sources]
        # one quiver call for every arrow: per-arrow patches would cost seconds a frame
        self.axes.quiver(
            start[:, 0], start[:, 1], delta[:, 0], delta[:, 1], angles="xy",
            scale_units="xy", scale=1.0, width=0.003, headwidth=3, headlength=4,
            color=MOVE_COLOUR,
            edgecolor=MOVE_COLOUR, linewidths=widths, alpha=0.8, zorder=3,
        )  # fmt: skip

    def close(self) -> None:
        """Close the figure."""
        self._plt.close(self.figure)


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: int = 4) -> Path:
    """Write rendered frames as an animated GIF, atomically (temp file, then rename)."""
    from PIL import Image

    if not frames:
        raise ValueError("save_gif: no frames to write")
    path = Path(path)
    images = [Image.fromarray(frame) for frame in frames]
    with atomic_output(path) as temporary:
        images[0].save(temporary, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)  # fmt: skip
    return path


def moves_of(plan: Any, n: int) -> np.ndarray:
    """(n, n) the vehicles a step's plan (`savmarl.envs.decisions.HourPlan`) sends between
    zones: its moves of parked vehicles, or, where it routes freed vehicles to one
    destination per zone, one for each zone that sends them elsewhere (the kernel does not
    count them by pair)."""
    moves = np.zeros((n, n), np.int64)
    if plan is None:
        return moves
    if plan.moves is not None:
        moves += np.asarray(plan.moves, np.int64)
    routing = np.asarray(plan.routing)
    if routing.ndim == 1:
        zones = np.arange(n)
        away = (routing >= 0) & (routing != zones)
        moves[zones[away], routing[away]] += 1
    return moves
