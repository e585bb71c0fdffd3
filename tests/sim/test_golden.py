"""A recorded fixed-seed run: a refactor that silently changes the dynamics fails here.

If a change to the dynamics is intended, regenerate with tests/golden/make_golden.py and say so.
"""

from __future__ import annotations

import json

import pytest

from tests.sim.golden.make_golden import GOLDEN, golden_run


def test_the_dynamics_match_the_recorded_run():
    recorded = json.loads(GOLDEN.read_text())
    now = golden_run()
    assert len(now) == len(recorded)
    for hour, (got, want) in enumerate(zip(now, recorded, strict=True)):
        assert got.keys() == want.keys(), hour
        for key, value in want.items():
            # counts exactly; money and distances to float round-off of a reordered sum
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-9), (hour, key)
