"""What every savmarl policy is: observations and masks in, the zones' joint action out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from savmarl.errors import ConfigError
from savmarl.scenario import HOURS_PER_WEEK, Scenario
from savmarl.validation import check_integer

MINUTES_PER_HOUR = 60


def check_step_minutes(step_minutes: Any, name: str = "step_minutes") -> int:
    """``step_minutes`` if it is a whole number of minutes that divides 60 (a step then never
    crosses an hour), else a `ConfigError`."""
    check_integer(name, step_minutes, 1, MINUTES_PER_HOUR)
    if MINUTES_PER_HOUR % step_minutes:
        raise ConfigError(name, step_minutes, "a whole number of minutes that divides 60")
    return int(step_minutes)


def steps_in_hours(hours: int, step_minutes: int) -> int:
    """The decision steps of ``step_minutes`` in ``hours`` hours (a window given in hours
    stays hours: 3 hours are 3 steps at 60 minutes, 36 at 5)."""
    return hours * MINUTES_PER_HOUR // step_minutes


def expected_requests(
    rates: np.ndarray, hour_of_week: int, minute: int, minutes: int
) -> np.ndarray:
    """(n, n) expected requests over the ``minutes`` from ``minute`` of hour ``hour_of_week``.

    ``rates`` are the scenario's (168, n, n) requests per hour of week; the clients of an hour
    arrive spread over it, so a part of an hour brings that part of its rate. Over whole hours
    from an hour's start the hours' rates are added as they are (at 60-minute steps, the
    study's numbers to the bit).
    """
    total = None
    start = minute
    hour = hour_of_week
    left = minutes
    while left > 0:
        span = min(left, MINUTES_PER_HOUR - start)
        part = rates[hour % HOURS_PER_WEEK]
        if span != MINUTES_PER_HOUR:
            part = part * (span / MINUTES_PER_HOUR)
        total = part if total is None else total + part
        left -= span
        hour, start = hour + 1, 0
    return total


@dataclass(frozen=True, eq=False)
class PolicyContext:
    """What a policy may know before the first step: the scenario, the action table and the
    decision step."""

    scenario: Scenario
    action_table: np.ndarray
    """(n, A) destination zone of each zone's action index (see `savmarl.envs.planner`)."""
    checkpoint: str | None = None
    """Where a trained policy's weights are; unused by the others."""
    step_minutes: int = MINUTES_PER_HOUR
    """Minutes per decision step, the env's ``step_minutes``: the baselines expect a step's
    share of the hourly demand rates and count their windows (given in hours) in steps."""

    def __post_init__(self) -> None:
        check_step_minutes(self.step_minutes)


def step_clock(info: Mapping[str, Any], step_minutes: int) -> tuple[int, int]:
    """(hour of week, minute within it) at which the coming step starts, from an env's info.

    The info's ``hour_of_week`` is the hour the coming step lies in and ``minute_of_hour``
    the minute of it at which the step starts (0 where the info has none: hourly steps).
    A minute that is not a multiple of ``step_minutes`` is a `ConfigError`: the policy was
    built for another step than the env's.
    """
    hour = int(info["hour_of_week"])
    minute = int(info.get("minute_of_hour", 0))
    if minute % step_minutes:
        raise ConfigError(
            "step_minutes", step_minutes,
            f"the env's step: its step starts at minute {minute} of the hour",
        )  # fmt: skip
    return hour, minute


class Policy(ABC):
    """Maps the planner's view of an hour to the zones' joint action, in the form of its
    `decision`: one action index per zone (``"destination"``), weights over each zone's choices
    (``"distribution"``) or each zone's desired share of the idle fleet (``"rebalance"``).

    ``observation`` is the global state of kind `observation` (the study's (3n,) state for the
    baselines), ``action_mask`` the (n, A) int8 mask and ``info`` the env's info of the previous
    step (flat: ``info["zone_movable"]`` and the other per-zone counts, ``info["hour_of_week"]``;
    see docs/envs.md). Policies draw randomness only from the generator made in `reset`.
    """

    name: str = ""
    decision: str = "destination"
    """What `act` returns: (n,) action indices (``"destination"``), (n, A) weights over the
    zones' choices (``"distribution"``) or (n,) desired shares of the idle fleet
    (``"rebalance"``); the env runs under this decision (`savmarl.envs.decisions`)."""
    observation: str = "study"
    """The observation `act` reads (`savmarl.vocabulary.OBSERVATIONS`); the rollout runs the
    env in it. The baselines read the study's shares; a learned policy the one it learnt on."""
    needs_what_if: bool = False
    """True for a planner that simulates its candidate plans: the rollout then sets
    ``what_if`` to the env's `FleetCore.what_if`."""

    def __init__(self, context: PolicyContext) -> None:
        self.context = context
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode; seeds the policy's own generator."""
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        """The coming hour's joint action, in the form of `decision` (see the class)."""
