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

REWARDS = ("paper", "total_cost", "cost_per_vehicle", "profit")
"""``"paper"``: the study's hourly reward (a sum of three means); ``"total_cost"``: minus the
step's dollars (waiting, empty driving and parking); ``"cost_per_vehicle"``: the same dollars
divided by the fleet size, a scale that suits learning on any city; ``"profit"``: the fares of
the clients picked up minus vehicle time, empty driving and parking (scenarios with fares)."""

MATCHINGS = ("radius", "zone")
"""Which vehicle serves a client: the one that reaches them first within the scenario's
pick-up radius, from any zone; or only a vehicle of the client's own zone (the AMoD
rebalancing literature's model, and RL4AMOD's)."""

PATIENCES = ("scenario", "step")
"""When an unassigned client gives up: after the scenario's ``max_wait_min``, or at the end of
the decision step they requested in (RL4AMOD's macro model)."""

PROTOCOL_NAMES = ("rl4amod",)
"""The env's protocol presets (`savmarl.envs.protocols.PROTOCOLS`, which holds what each sets):
``"rl4amod"``, RL4AMOD's macro protocol."""

OBSERVATIONS = ("study", "extended", "forecast")
"""``"study"``: the study's 3n state (demand, fleet and free-parking shares per zone);
``"extended"``: per zone idle, incoming and busy vehicles, queued clients, free parking and the
coming hour's expected requests, plus the clock; ``"forecast"``: the extended one with, per
zone, the vehicles free and the requests expected over the next six steps and the zone's
relative fare (docs/envs.md)."""

MASK_MODES = ("dict", "info")
"""Where an env hands out the action mask: inside a Dict observation, or in the info."""

RENDER_MODES = ("human", "rgb_array")

NETWORKS = ("mlp", "graph")
"""A learner's network: fully connected, or message passing over the zone graph (the learners
are registered, with the networks each supports, in `savmarl.policies.algorithms`)."""
REINFORCE_BASELINES = ("none", "hour", "value")
"""What REINFORCE subtracts from its returns: nothing, a per-hour moving average, or a learned
value of the state (a value head)."""

SHARING = ("centralised", "shared", "independent")
"""How a learner covers the zones: one planner network, one network shared by the zones (the
zone index is an input), or one network per zone."""

BACKENDS = ("local", "ray")
"""Where an experiment's runs execute: local processes or a Ray cluster."""

PLANNER_ID = "savmarl/FleetPlanner-v0"
"""The Gymnasium id of the one-planner env, registered on ``import savmarl``."""
