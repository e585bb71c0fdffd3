"""Settings of the whole suite.

Under pytest-xdist (``make test``: ``-n 2 --dist loadgroup``) a module-scoped fixture is set up
once in every worker that runs one of its tests. The module fixtures here each run an
experiment, a training run or a long simulation, so the tests sharing one are kept on one
worker: each such test gets the ``xdist_group`` of its module, and the fixture is made once.
"""

from __future__ import annotations

import pytest


def _uses_module_fixture(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(definitions[-1].scope == "module" for definitions in info.name2fixturedefs.values())


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):  # the RL clients' venvs have no xdist
        return
    for item in items:
        if _uses_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
