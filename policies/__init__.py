"""savmarl's policies behind one interface, by registered name.

The registry names each policy's class by import path, so listing policies (as every CLI
command does) imports neither torch nor scipy; a class is imported when it is first built.
Each entry also says what the policy needs: a trained policy reads its weights from a
checkpoint (``savmarl train`` writes one), a fixed policy needs nothing.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import MappingProxyType

from savmarl.errors import ConfigError
from savmarl.policies.algorithms import ALGORITHMS
from savmarl.policies.base import Policy, PolicyContext


@dataclass(frozen=True)
class PolicyEntry:
    """One registered policy: where its class is, and what it needs."""

    target: str
    """``"module:Class"`` of the policy."""
    trained: bool = False
    """True for a learned policy, which needs a checkpoint of trained weights."""
    summary: str = ""
    """One line on what the policy does."""
    draws: bool = False
    """True where the policy draws from its own generator, so that its seed changes what it
    does; a fixed policy that draws nothing plays the same week the same way under any seed."""
    perfect_information: bool = False
    """True where the policy reads the coming clients themselves: a reference for headroom,
    never a deployable baseline (nor the "best baseline" a report compares against)."""


POLICIES: MappingProxyType[str, PolicyEntry] = MappingProxyType(
    {
        "stay": PolicyEntry("savmarl.policies.heuristics:StayPolicy", summary="never relocate"),
        "random": PolicyEntry(
            "savmarl.policies.heuristics:RandomPolicy",
            summary="a uniformly random legal action",
            draws=True,
        ),
        "imbalance": PolicyEntry(
            "savmarl.policies.rebalancing:BlockBalancePolicy",
            summary="Fagnant & Kockelman's block balance: idle surplus pushed to deficit zones",
        ),
        "imbalance_literal": PolicyEntry(
            "savmarl.policies.imbalance:LiteralImbalancePolicy",
            summary="the study's imbalance rule read literally, one destination per zone",
            draws=True,
        ),
        "imbalance_destination": PolicyEntry(
            "savmarl.policies.imbalance:ImbalancePolicy",
            summary="surplus zones name deficit zones, one destination per zone",
            draws=True,
        ),
        "lp": PolicyEntry(
            "savmarl.policies.rebalancing:FluidLPPolicy",
            summary="Pavone et al.'s rate-balancing LP for the coming hour, as counts",
        ),
        "lp_surplus": PolicyEntry(
            "savmarl.policies.rebalancing:SurplusLPPolicy",
            summary="idle surplus over the coming hour's need sent to zones short of it",
        ),
        "lp_parking": PolicyEntry(
            "savmarl.policies.rebalancing:ParkingLPPolicy",
            summary="lp_surplus, then the surplus left parks where the fee saved beats the drive",
        ),
        "lp_destination": PolicyEntry(
            "savmarl.policies.lp:LPPolicy",
            summary="the movable fleet shared out by need, one destination per zone",
            draws=True,
        ),
        "equal_distribution": PolicyEntry(
            "savmarl.policies.equal_distribution:EqualDistributionPolicy",
            summary="RL4AMOD's equal distribution: the same share of the idle fleet in every zone",
        ),
        "mpc": PolicyEntry(
            "savmarl.policies.rebalancing:LookaheadPolicy",
            summary="the best of the baselines' plans, simulated 3 hours on the demand model",
            draws=True,
        ),
        "oracle": PolicyEntry(
            "savmarl.policies.rebalancing:OraclePolicy",
            summary="the same, simulated on the actual coming clients: an upper reference",
            perfect_information=True,
        ),
        "flow_mpc": PolicyEntry(
            "savmarl.policies.flow:FlowMPCPolicy",
            summary="a time-expanded network LP over the next 3 hours on the expected requests",
        ),
        "flow_oracle": PolicyEntry(
            "savmarl.policies.flow:FlowOraclePolicy",
            summary="the same LP on the actual coming clients: a perfect-information reference",
            perfect_information=True,
        ),
        # every learner's trained policy, from its registry entry
        **{
            name: PolicyEntry(entry.policy, trained=True, summary=entry.summary)
            for name, entry in ALGORITHMS.items()
        },
    }
)
"""Registered name -> `PolicyEntry`."""


def list_policies() -> list[str]:
    """Registered policy names."""
    return list(POLICIES)


def trained_policies() -> list[str]:
    """The names of the policies that need a checkpoint."""
    return [name for name, entry in POLICIES.items() if entry.trained]


def fixed_policies() -> list[str]:
    """The names of the policies that need no training: the baselines."""
    return [name for name, entry in POLICIES.items() if not entry.trained]


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name`` (a trained policy's: its algorithm's own class)."""
    if name not in POLICIES:
        raise ConfigError("policy", name, f"one of: {', '.join(POLICIES)}")
    module, attribute = POLICIES[name].target.split(":")
    found = getattr(importlib.import_module(module), attribute)
    return found.of(name) if POLICIES[name].trained else found


def make_policy(name: str, context: PolicyContext) -> Policy:
    """Build the policy registered as ``name``."""
    return policy_class(name)(context)


__all__ = [
    "POLICIES",
    "Policy",
    "PolicyContext",
    "PolicyEntry",
    "fixed_policies",
    "list_policies",
    "make_policy",
    "policy_class",
    "trained_policies",
]
