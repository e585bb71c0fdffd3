"""The env seeds of a run's weeks: training, validation and evaluation, never overlapping."""

from __future__ import annotations

import numpy as np

EVAL_SEED_OFFSET = 2**32
"""Evaluation week i runs on env seed 2**32 + i. Training weeks' seeds (`week_seed`) are 32-bit
values, below 2**32, so no evaluation week is ever a training week, whatever the run seed; and
every run, learner or baseline, of any seed, is evaluated on the same weeks."""


def evaluation_seed(index: int) -> int:
    """The env seed of evaluation week ``index``: the same for every run."""
    return EVAL_SEED_OFFSET + int(index)


VALIDATION_STREAM = 0x5EED_E7A1
"""The first entropy word of the validation weeks' seeds (`validation_seeds`): a stream apart
from training's. Its values are below 2**32, so no validation week is an evaluation week."""


def training_seeds(run_seed: int, weeks: int) -> set[int]:
    """The env seeds of a run's training weeks."""
    return {week_seed(run_seed, week) for week in range(weeks)}


def validation_seeds(count: int, training: set[int]) -> list[int]:
    """``count`` env seeds from the validation stream, none of them in ``training``.

    The weeks a run chooses its checkpoint on (``validation_weeks``) and a tuning study
    chooses its settings on: never trained on, and never the evaluation weeks that report.
    """
    seeds: list[int] = []
    index = 0
    while len(seeds) < count:
        seed = int(np.random.SeedSequence([VALIDATION_STREAM, index]).generate_state(1)[0])
        if seed not in training:
            seeds.append(seed)
        index += 1
    return seeds


def week_seed(run_seed: int, week: int) -> int:
    """The env seed of a training week: fixed by the run seed, whatever happened before."""
    return int(np.random.SeedSequence([run_seed, week]).generate_state(1)[0])
