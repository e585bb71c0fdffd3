"""Regenerate the golden run: ``python tests/golden/make_golden.py``.

Do this only when a change to the dynamics is intended, and say so in the commit message.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from savmarl.scenario import get_builtin
from savmarl.sim import Simulator

GOLDEN = Path(__file__).with_name("atlanta21_random_seed7_48h.json")
HOURS = 48


def golden_run() -> list[dict]:
    """48 hours of atlanta21, seed 7, destinations drawn uniformly from all zones."""
    scenario = get_builtin("atlanta21")
    sim = Simulator(scenario)
    sim.reset(seed=7)
    decisions = np.random.default_rng(7)
    return [
        sim.step(decisions.integers(0, scenario.n_zones, scenario.n_zones)).as_dict()
        for _ in range(HOURS)
    ]


if __name__ == "__main__":
    temporary = GOLDEN.with_suffix(".tmp")
    temporary.write_text(json.dumps(golden_run(), indent=1) + "\n")
    os.replace(temporary, GOLDEN)
    print(f"wrote {GOLDEN}")
