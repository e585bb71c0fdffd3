"""Protocol presets: the env options that put savmarl on another benchmark's footing.

A preset is a name that stands for a set of env options, some of them read from the scenario
(its start hour, its reference step). `apply_protocol` is the one place a preset is turned
into an `EnvConfig`; the factories (`savmarl.fleet_v0.parallel_env`, the Gymnasium planner)
and the command call it, so nothing outside this module compares protocol names.

An option a preset sets may not be set otherwise at the same time: given explicitly with the
preset, or changed from its default in the config the preset applies to, with another value
than the preset's, it is one `ConfigError` naming the option. The options a preset leaves
alone (the actions, the decision, the observation, ...) combine with it freely.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from savmarl.envs.core import EnvConfig
from savmarl.errors import ConfigError
from savmarl.scenario import Scenario
from savmarl.vocabulary import PROTOCOL_NAMES

RL4AMOD_EPISODE_STEPS = 20
"""RL4AMOD's episodes: 20 decision steps."""


@dataclass(frozen=True)
class Protocol:
    """A named preset of env options."""

    name: str
    description: str
    """One line: what the preset reproduces."""
    options: Callable[[Scenario], dict[str, Any]]
    """The env options it sets on a scenario."""


def _rl4amod_options(scenario: Scenario) -> dict[str, Any]:
    # the scenario's start hour (start_hour counts from it), its source's decision step,
    # 20 steps, own-zone matching, one step of patience, and fares minus costs (the
    # scenario's vehicle_cost_per_min is RL4AMOD's beta)
    return {
        "start_hour": 0,
        "step_minutes": scenario.reference_step_minutes,
        "episode_steps": RL4AMOD_EPISODE_STEPS,
        "matching": "zone",
        "patience": "step",
        "reward": "profit",
    }


PROTOCOLS: dict[str, Protocol] = {
    "rl4amod": Protocol(
        "rl4amod",
        "RL4AMOD's macro protocol: 20 steps of the city's reference length from its start "
        "hour, own-zone matching, clients lost after one step, and profit as the reward",
        _rl4amod_options,
    ),
}
"""Every preset by name (`savmarl.vocabulary.PROTOCOL_NAMES` lists the names, for choices
that must not load the envs)."""


def protocol_options(name: str, scenario: Scenario) -> dict[str, Any]:
    """The env options preset ``name`` sets on ``scenario``."""
    if name not in PROTOCOLS:
        raise ConfigError("protocol", name, f"None or one of {PROTOCOL_NAMES}")
    return PROTOCOLS[name].options(scenario)


def apply_protocol(
    name: str | None,
    scenario: Scenario,
    config: EnvConfig | None = None,
    explicit: Mapping[str, Any] | None = None,
) -> EnvConfig:
    """``config`` (default: all defaults) with ``explicit`` options and preset ``name`` set.

    ``name=None``: no preset; the result is ``EnvConfig.build(config, **explicit)``. Otherwise
    the preset's options join the others; one that the config changed from its default, or
    that ``explicit`` gives, with another value than the preset's is a `ConfigError`.
    """
    explicit = dict(explicit or {})
    built = EnvConfig.build(config, **explicit)
    if name is None:
        return built
    preset = protocol_options(name, scenario)
    given = {**(config.changed() if config is not None else {}), **explicit}
    for option, value in sorted(given.items()):
        if option in preset and preset[option] != value:
            raise ConfigError(
                option, value, f"{preset[option]!r}, as protocol {name!r} sets it on "
                f"{scenario.name!r} (leave {option} out, or leave out the protocol)",
            )  # fmt: skip
    # a changed episode_hours against the preset's episode_steps: EnvConfig's own error
    return built.replace(**preset)
