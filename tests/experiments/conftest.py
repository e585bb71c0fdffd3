"""One run store for the quick experiments of a test session.

Several tests run quick experiments that plan some of the same runs (the same run ids); with
one store, each run is computed once per session and the others reuse it, as ``--runs`` does
for experiments sharing a folder. Under pytest-xdist the workers share it too: `execute` holds
each run folder's lock while it runs and checks ``done.json`` again once it holds it, so a
worker reaching a run another worker is computing waits for it and then reuses it, and a
report reads only complete runs (``done.json`` is written last, atomically).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def run_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's run folder, for ``--runs``."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return tmp_path_factory.mktemp("runs")
    # every worker's base temporary folder sits in the session's one: share a folder there
    root = tmp_path_factory.getbasetemp().parent
    store = root / "runs"
    store.mkdir(exist_ok=True)  # whichever worker comes first creates it
    return store
