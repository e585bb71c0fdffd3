"""Pictures of the city drawn from simulator state only: zones, vehicles by state, waiting clients.

matplotlib is imported here and nowhere in the core, and only when something is rendered.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from savmarl.io import atomic_output
from savmarl.scenario import DAY_NAMES, HOURS_PER_DAY, Scenario
from savmarl.sim import HourMetrics, Simulator
from savmarl.sim.state import STATE_NAMES

STATE_COLOURS = ("#4c72b0", "#dd8452", "#8172b3", "#c44e52", "#55a868")
WAITING_COLOUR = "#d62728"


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

    def draw(self, sim: Simulator, metrics: HourMetrics | None = None) -> np.ndarray | None:
        """Draw the current state; pixels (H, W, 3) uint8 in ``rgb_array`` mode."""
        ax = self.axes
        ax.clear()
        scenario = self.scenario
        xy = scenario.centroids_km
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
        day, hour = divmod(sim.hour_of_week, HOURS_PER_DAY)
        title = f"{scenario.name}  {DAY_NAMES[day]} {hour:02d}:00  waiting {int(waiting.sum())}"
        if metrics is not None:
            title += f"  served {metrics.served}  reward {metrics.paper_reward:.2f}"
        ax.set_title(title, fontsize=9)
        self.figure.canvas.draw()
        if self.mode == "human":
            self._plt.pause(0.001)
            return None
        pixels = np.asarray(self.figure.canvas.buffer_rgba())
        return pixels[:, :, :3].copy()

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
