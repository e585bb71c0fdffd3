"""Every learner algorithm, registered once: what it is, what it learns on, and how it is tuned.

A new algorithm is its learner module plus one `Algorithm` entry in `ALGORITHMS`: training,
the trained policy, ``savmarl train`` and ``savmarl tune``, the experiments' labels and every
check of what the algorithm supports read the entry. Nothing else compares algorithm names.

The module imports no torch: listing the algorithms (as every command's parser does) stays
light, and a learner's class is imported when one is first built (`Algorithm.learner_class`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from savmarl.errors import ConfigError
from savmarl.vocabulary import REINFORCE_BASELINES, SHARING

SearchSpace = Mapping[str, tuple]
"""A tuning search space: a `LearnerConfig` field -> ``("float" | "int", low, high, log)`` or
``("categorical", choices)`` (docs/learners.md). ``hidden`` is drawn as text ("120,120")."""

COMMON_SPACE: SearchSpace = MappingProxyType(
    {
        "learning_rate": ("float", 1e-4, 1e-2, True),
        "gamma": ("float", 0.5, 0.99, False),
        "reward_scale": ("float", 0.01, 1.0, True),
        "hidden": ("categorical", ("64,64", "120,120", "256,256")),
    }
)
"""What every algorithm's search space draws."""

DQN_SECTION = (
    *("buffer_size", "batch_size", "learning_starts", "train_every", "target_update_every"),
    *("epsilon_start", "epsilon_end", "epsilon_fraction", "target_tau", "learning_rate_decay"),
)
"""The `LearnerConfig` fields of DQN, Double DQN and VDN."""
DQN_SPACE: SearchSpace = MappingProxyType(
    {
        **COMMON_SPACE,
        "batch_size": ("categorical", (32, 64, 128)),
        "target_update_every": ("int", 100, 2000, True),
        "epsilon_fraction": ("float", 0.05, 0.5, False),
        "epsilon_end": ("float", 0.01, 0.2, True),
    }
)
PPO_SECTION = (
    *("rollout_hours", "ppo_epochs", "minibatch_size", "clip_range", "gae_lambda"),
    *("entropy_coef", "value_coef", "network", "graph_layers", "graph_neighbours"),
    "simplex_head",
)
"""The `LearnerConfig` fields of PPO."""
A2C_SECTION = (
    *("rollout_hours", "gae_lambda", "entropy_coef", "value_coef", "network", "graph_layers"),
    "simplex_head",
)
"""The `LearnerConfig` fields of A2C."""
SAC_SECTION = (
    *("buffer_size", "batch_size", "learning_starts", "train_every", "network", "graph_layers"),
    *("tau", "initial_alpha", "learn_alpha", "target_entropy", "critic_learning_rate"),
)
"""The `LearnerConfig` fields of SAC."""
GRAPH_DIRICHLET = {
    "decisions": ("rebalance",),
    "sharing": ("centralised", "shared"),
    "networks": ("graph",),
}
"""A2C's and SAC's support: the idle fleet's desired distribution, on the allowed-move graph,
one actor for the planner or shared by the zones."""


@dataclass(frozen=True)
class Algorithm:
    """One registered learner algorithm."""

    label: str
    """How reports and tables name it ("DQN")."""
    learner: str
    """``"module:Class"`` of its learner (the `savmarl.policies.learning.Learner` interface)."""
    summary: str
    """One line on what it is, for ``savmarl simulate --help`` and the docs."""
    section: tuple[str, ...]
    """The `LearnerConfig` fields of its own (the others are common to every learner)."""
    search_space: SearchSpace
    """What ``savmarl tune`` draws for it."""
    policy: str = "savmarl.policies.learned:TrainedPolicy"
    """``"module:Class"`` of the policy that plays its checkpoints: a `TrainedPolicy`, whose
    ``of(name)`` gives the algorithm's own class."""
    decisions: tuple[str, ...] = ("destination",)
    """The env decisions it learns (`savmarl.vocabulary.DECISIONS`)."""
    sharing: tuple[str, ...] = SHARING
    """How it may cover the zones (`savmarl.vocabulary.SHARING`)."""
    networks: tuple[str, ...] = ("mlp",)
    """The networks it can learn with (`savmarl.vocabulary.NETWORKS`)."""
    in_study: bool = False
    """One of the study's three learners."""
    week_cost_s: float = 0.2
    """Rough seconds per training week on atlanta21 on one core: an experiment starts its
    longest runs first. Results never depend on it."""

    def learner_class(self) -> type:
        """The learner class (imported here, on first use)."""
        module, attribute = self.learner.split(":")
        return getattr(importlib.import_module(module), attribute)


ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(
    {
        "dqn": Algorithm(
            label="DQN",
            learner="savmarl.policies.learners:DQNLearner",
            summary="a trained DQN",
            section=DQN_SECTION,
            search_space=DQN_SPACE,
            in_study=True,
            week_cost_s=1.2,
        ),
        "ddqn": Algorithm(
            label="DDQN",
            learner="savmarl.policies.learners:DoubleDQNLearner",
            summary="a trained DDQN",
            section=DQN_SECTION,
            search_space=DQN_SPACE,
            in_study=True,
            week_cost_s=1.2,
        ),
        "reinforce": Algorithm(
            label="REINFORCE",
            learner="savmarl.policies.learners:ReinforceLearner",
            summary="a trained REINFORCE policy",
            section=("baseline", "update_hours", "episodes_per_batch"),
            search_space=MappingProxyType(
                {**COMMON_SPACE, "baseline": ("categorical", REINFORCE_BASELINES)}
            ),
            in_study=True,
            week_cost_s=0.4,
        ),
        "ppo": Algorithm(
            label="PPO",
            learner="savmarl.policies.ppo:PPOLearner",
            summary="a trained PPO actor",
            section=PPO_SECTION,
            search_space=MappingProxyType(
                {
                    **COMMON_SPACE,
                    "rollout_hours": ("categorical", (24, 84, 168)),
                    "ppo_epochs": ("int", 2, 15, False),
                    "minibatch_size": ("categorical", (24, 42, 84)),
                    "clip_range": ("float", 0.1, 0.3, False),
                    "gae_lambda": ("float", 0.8, 1.0, False),
                    "entropy_coef": ("float", 1e-4, 0.05, True),
                    "value_coef": ("float", 0.25, 1.0, False),
                }
            ),
            decisions=("destination", "distribution", "rebalance"),
            networks=("mlp", "graph"),
        ),
        "vdn": Algorithm(
            label="VDN",
            learner="savmarl.policies.vdn:VDNLearner",
            summary="a trained VDN",
            section=DQN_SECTION,
            search_space=DQN_SPACE,
        ),
        "a2c": Algorithm(
            label="A2C",
            learner="savmarl.policies.a2c:A2CLearner",
            summary="a trained A2C graph actor of the idle fleet's desired distribution",
            section=A2C_SECTION,
            search_space=MappingProxyType(
                {
                    **COMMON_SPACE,
                    "rollout_hours": ("categorical", (5, 10, 20)),
                    "gae_lambda": ("float", 0.8, 1.0, False),
                    "entropy_coef": ("float", 1e-4, 0.05, True),
                    "value_coef": ("float", 0.25, 1.0, False),
                }
            ),
            **GRAPH_DIRICHLET,
            week_cost_s=1.0,
        ),
        "sac": Algorithm(
            label="SAC",
            learner="savmarl.policies.sac:SACLearner",
            summary="a trained SAC graph actor of the idle fleet's desired distribution",
            section=SAC_SECTION,
            search_space=MappingProxyType(
                {
                    **COMMON_SPACE,
                    "batch_size": ("categorical", (32, 64, 128)),
                    "critic_learning_rate": ("float", 1e-4, 1e-2, True),
                    "tau": ("float", 1e-3, 0.05, True),
                    "target_entropy": ("float", -3.0, 0.0, False),
                }
            ),
            **GRAPH_DIRICHLET,
            week_cost_s=8.0,
        ),
    }
)
"""Registered name -> `Algorithm`, in the order commands list them."""

ALGORITHM_NAMES: tuple[str, ...] = tuple(ALGORITHMS)
"""Every learner: the study's, PPO (clipped actor-critic), VDN (the DQN whose per-zone values
sum to the joint value), and A2C and SAC (graph actor-critics of the idle fleet's desired
distribution)."""
STUDY_ALGORITHMS: tuple[str, ...] = tuple(n for n, a in ALGORITHMS.items() if a.in_study)
"""The study's learners: DQN, Double DQN and REINFORCE."""


def algorithm(name: str) -> Algorithm:
    """The entry of ``name``; an unknown name is a `ConfigError` listing the algorithms."""
    if name not in ALGORITHMS:
        raise ConfigError("algorithm", name, f"one of {ALGORITHM_NAMES}")
    return ALGORITHMS[name]


def check_supported(
    name: str, *, decision: str | None = None, sharing: str | None = None,
    network: str | None = None,
) -> Algorithm:  # fmt: skip
    """``name``'s entry, once it is known to learn with the given decision, sharing and
    network; otherwise one `ConfigError` naming the option and what ``name`` supports."""
    entry = algorithm(name)
    for option, value, supported in (
        ("decision", decision, entry.decisions),
        ("sharing", sharing, entry.sharing),
        ("network", network, entry.networks),
    ):
        if value is not None and value not in supported:
            others = [n for n, a in ALGORITHMS.items() if value in getattr(a, _PLURAL[option])]
            raise ConfigError(
                option, value, f"one of {supported} for {name} ({value!r} is learnt by "
                f"{', '.join(others) or 'no algorithm'})",
            )  # fmt: skip
    return entry


_PLURAL = {"decision": "decisions", "sharing": "sharing", "network": "networks"}


def check_own_fields(name: str, given: dict[str, object]) -> None:
    """One `ConfigError` for the first of the ``given`` learner fields that belongs to other
    algorithms' sections and not to ``name``'s: ``name`` would never read it."""
    entry = algorithm(name)
    for field, value in given.items():
        owners = [n for n, a in ALGORITHMS.items() if field in a.section]
        if owners and field not in entry.section:
            raise ConfigError(
                f"learner.{field}", value,
                f"left out: {name} does not read it (a setting of {', '.join(owners)})",
            )  # fmt: skip
