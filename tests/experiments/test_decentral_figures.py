"""The training-time evaluation curves of docs/experiments/stability-curves.png."""

from __future__ import annotations

from savmarl.experiments.figures import plot_evaluation_curves

PNG = b"\x89PNG\r\n\x1a\n"


def test_evaluation_curves_draw_one_panel_per_configuration_byte_for_byte(tmp_path):
    panels = {
        "defaults": {"seed 0": [(3, 853_000.0), (6, 930_000.0)], "seed 1": [(3, 853_000.0)]},
        "target_tau=0.005": {"seed 0": [(3, 853_000.0), (6, 915_000.0)]},
        "learning_rate=3e-4": {"seed 0": [(3, 853_000.0), (6, 1_000_000.0)]},
    }
    first = plot_evaluation_curves(panels, tmp_path / "a.png", title="curves").read_bytes()
    again = plot_evaluation_curves(panels, tmp_path / "b.png", title="curves").read_bytes()
    assert first.startswith(PNG) and first == again
    fewer = plot_evaluation_curves(dict(list(panels.items())[:1]), tmp_path / "c.png")
    assert fewer.read_bytes() != first
