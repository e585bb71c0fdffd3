"""The names savmarl's options take, defined once and free of torch, gymnasium and scipy.

The envs, the policies, the experiments and every command-line choice read them from here, so
a name is added in one place and listing the choices imports nothing heavy.
"""

from __future__ import annotations

ACTION_KINDS = ("nearest", "all")
"""A zone's choices: its ``k`` nearest zones (itself first), or every zone."""

DECISIONS = ("destination", "distribution", "rebalance")
"""What a zone's action is: one destination for its freed vehicles, a probability vector over
destinations, or (for the planner) a desired share of the idle fleet, turned into moves by a
min-cost flow."""

REWARDS = ("paper", "total_cost")
"""``"paper"``: the study's hourly reward (a sum of three means); ``"total_cost"``: minus the
hour's dollars (waiting, empty driving and parking)."""

MASK_MODES = ("dict", "info")
"""Where an env hands out the action mask: inside a Dict observation, or in the info."""

RENDER_MODES = ("human", "rgb_array")

STUDY_ALGORITHMS = ("dqn", "ddqn", "reinforce")
"""The study's learners: DQN, Double DQN and REINFORCE."""

ALGORITHMS = (*STUDY_ALGORITHMS, "ppo", "vdn")
"""Every learner: the study's, PPO (clipped actor-critic) and VDN (the DQN whose per-zone values
sum to the joint value)."""

NETWORKS = ("mlp", "graph")
"""The PPO actor-critic's network: fully connected, or message passing over the zone graph."""

SHARING = ("centralised", "shared", "independent")
"""How a learner covers the zones: one planner network, one network shared by the zones (the
zone index is an input), or one network per zone."""

BACKENDS = ("local", "ray")
"""Where an experiment's runs execute: local processes or a Ray cluster."""

PLANNER_ID = "savmarl/FleetPlanner-v0"
"""The Gymnasium id of the one-planner env, registered on ``import savmarl``."""
