"""Fixtures the command's tests share."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.commands import in_process

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A folder holding tiny3 and a one-week DQN run of it (2 nearest zones) in ``o``."""
    folder = tmp_path_factory.mktemp("trained")
    shutil.copytree(TINY3, folder / "tiny3")
    command = ["train", "dqn", "--scenario", folder / "tiny3", "--k", "2", "--weeks", "1",
               "--quiet", "--out", folder / "o"]  # fmt: skip
    assert in_process(*command) == 0
    return folder
