"""Training a run whole, and again cut short and resumed: the scaffold of the resume tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from savmarl.policies.checkpoint import load_checkpoint
from savmarl.policies.config import LearnerConfig
from savmarl.policies.training import train


class Interrupted(Exception):
    """Raised from the progress callback to stop a run, as a kill would."""


def whole_and_resumed(
    tmp_path: Path, scenario: Any, config: LearnerConfig, env: Any, weeks_before_stop: int
) -> tuple[Any, Any]:
    """``config`` trained whole (``whole.pt``), then again (``cut.pt``) stopped once its
    checkpoint holds ``weeks_before_stop`` weeks and resumed; the two runs' results."""
    whole = train(scenario, config, env=env, checkpoint=tmp_path / "whole.pt")

    def stop(record) -> None:
        if record.week == weeks_before_stop - 1:
            raise Interrupted

    cut = tmp_path / "cut.pt"
    with pytest.raises(Interrupted):
        train(scenario, config, env=env, checkpoint=cut, on_week=stop)
    assert len(load_checkpoint(cut)["weeks"]) == weeks_before_stop
    return whole, train(scenario, config, env=env, checkpoint=cut)
