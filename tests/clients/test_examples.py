"""Each script in examples/ trains with its RL library for a handful of steps (``-m clients``).

The clients live in their own virtual environments (``make test-clients``; RLlib needs one of
its own), so a test whose library is missing is skipped, unless the environment variable
``SAVMARL_REQUIRE_CLIENTS`` names that library: then it fails, and CI cannot pass by skipping.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CLIENTS = {
    "agilerl_maddpg.py": "agilerl",
    "torchrl_mappo.py": "torchrl",
    "benchmarl_task.py": "benchmarl",
    "rllib_ppo.py": "ray.rllib",
    "sb3_maskable_ppo.py": "sb3_contrib",
    "sb3_ppo_supersuit.py": "stable_baselines3",
}
"""Each example and the module of the library it trains with."""


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # the parent package is missing
        return False


@pytest.mark.clients
@pytest.mark.parametrize(("script", "module"), sorted(CLIENTS.items()))
def test_the_example_trains_a_few_steps(script, module):
    required = os.environ.get("SAVMARL_REQUIRE_CLIENTS", "").split()
    if not _installed(module):
        if module in required:
            pytest.fail(f"{module} is required (SAVMARL_REQUIRE_CLIENTS) but not installed")
        pytest.skip(f"{module} is not installed here")
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--quick"],
        capture_output=True, text=True, timeout=900, cwd=EXAMPLES.parent,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-6000:]
    assert "trained" in done.stdout.splitlines()[-1], done.stdout[-3000:]


def test_every_example_has_a_client_test():
    scripts = {path.name for path in EXAMPLES.glob("*.py")}
    assert scripts == set(CLIENTS)
