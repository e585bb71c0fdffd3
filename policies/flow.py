"""The flow planners: a time-expanded network LP re-solved at every decision (``flow_mpc``,
``flow_oracle``).

At each decision each solves `savmarl.policies.flownet.plan_lp` over the next ``horizon`` hours
(default 3) from the simulator's current state: parked vehicles, vehicles on a leg (free where
and when it ends), queued clients. The network's step is the simulator's step
(`Simulator.step_minutes`) where that is at most ``step_min`` minutes (default 15), and
otherwise the longest divisor of it that is (15 minutes for hourly steps). It follows the
simulator's matching and patience (`savmarl.policies.flownet.Rules`) and minimises its total
cost, or with ``objective="profit"`` maximises its profit. ``flow_mpc`` plans against the
scenario's expected requests, ``flow_oracle`` against the actual coming clients, read without
changing them (`Simulator.upcoming_requests`). The plan's first relocations are carried out
under the ``rebalance`` decision: parked vehicles moved as whole counts along the action
table's moves; vehicles freed during the step stay where they drop their clients (that
decision has no routing), and the next decision's plan moves them if it pays.

They read the simulator itself, not only the env's info: the rollout hands it over
(``needs_simulator``; `savmarl.envs.rollout.play_episode`), as it hands ``mpc`` its what-if.
On the planner env by hand: ``policy.simulator = env.core.sim``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.errors import ConfigError
from savmarl.policies.base import PolicyContext
from savmarl.policies.flownet import (
    COST,
    OBJECTIVES,
    PROFIT,
    Bound,
    Demand,
    Plan,
    PlanState,
    Rules,
    actual_demand,
    bound_lp,
    check_step,
    expected_demand,
    plan_lp,
)
from savmarl.policies.rebalancing import _CountPolicy, shares_after
from savmarl.scenario import HOURS_PER_DAY, HOURS_PER_WEEK, Scenario
from savmarl.sim import Requests, Simulator
from savmarl.sim.state import (
    CLIENT_DESTINATION,
    CLIENT_ORIGIN,
    CLIENT_PICKUP_TIME,
    CRUISING,
    IN_SERVICE,
    LEG_END,
    Q_ALIVE,
    Q_DESTINATION,
    Q_ORIGIN,
    Q_REQUEST_TIME,
    Q_VOT,
    QUEUE_HEAD,
    QUEUE_LEN,
    RELOCATING,
    STATE,
    TO_PICKUP,
    ZONE,
)
from savmarl.validation import check_choice, check_integer


def plan_state(sim: Simulator) -> PlanState:
    """The state a plan starts from, read off ``sim`` between hours."""
    s = sim.state
    now = sim.time_min
    vi, vf = s.vehicle_int, s.vehicle_float
    state = vi[:, STATE]
    on_leg = (state == CRUISING) | (state == RELOCATING) | (state == IN_SERVICE)
    to_pickup = state == TO_PICKUP
    origin, destination = vi[to_pickup, CLIENT_ORIGIN], vi[to_pickup, CLIENT_DESTINATION]
    tt = sim.scenario.travel_time_min[sim.hour_of_week % HOURS_PER_DAY]
    # a vehicle driving to a client is free at the client's destination, a trip after pick-up
    done = vf[to_pickup, CLIENT_PICKUP_TIME] + tt[origin, destination]
    capacity = len(s.queue_int)
    rows = (s.counters[QUEUE_HEAD] + np.arange(s.counters[QUEUE_LEN])) % capacity
    rows = rows[s.queue_int[rows, Q_ALIVE] == 1]
    return PlanState(
        hour_of_week=int(sim.hour_of_week),
        parked=sim.parked_per_zone(),
        free_zone=np.concatenate([vi[on_leg, ZONE], destination]),
        free_at=np.concatenate([vf[on_leg, LEG_END], done]) - now,
        queued_origin=s.queue_int[rows, Q_ORIGIN].copy(),
        queued_destination=s.queue_int[rows, Q_DESTINATION].copy(),
        queued_vot=s.queue_float[rows, Q_VOT].copy(),
        queued_waited=now - s.queue_float[rows, Q_REQUEST_TIME],
        minute_of_hour=int(round(now)) % 60,
    )


def network_step(decision_min: int, longest: int) -> int:
    """The network's step for a simulator deciding every ``decision_min`` minutes: the longest
    divisor of ``decision_min`` that is at most ``longest`` minutes."""
    return max(d for d in range(1, min(decision_min, longest) + 1) if decision_min % d == 0)


class FlowMPCPolicy(_CountPolicy):
    """The planning LP against the scenario's expected requests (``flow_mpc``).

    Deployable: it reads the current state and the demand model, never the coming clients, and
    draws nothing.
    """

    name = "flow_mpc"
    needs_simulator = True
    simulator: Simulator | None = None
    """The env's simulator, set by the rollout (read only, never stepped)."""

    def __init__(
        self,
        context: PolicyContext,
        *,
        horizon: int = 3,
        step_min: int = 15,
        objective: str | None = None,
    ) -> None:
        super().__init__(context)
        if objective is None:  # the env's: profit where it pays profit, else cost
            objective = PROFIT if context.reward == PROFIT else COST
        self.horizon = check_integer("horizon", horizon, 1)
        """Hours planned ahead."""
        self.step_min = check_step(step_min)
        """The longest network step, minutes (`network_step`)."""
        self.objective = check_choice("objective", objective, OBJECTIVES)
        """``"cost"`` (the simulator's total cost) or ``"profit"`` (its profit; the scenario
        needs fares): what the plans optimise. By default the one the env rewards
        (`PolicyContext.reward`)."""
        Rules(objective=self.objective).check(context.scenario, self.step_min)
        self.last_plan: Plan | None = None
        """The plan of the last decision."""

    def demand(self, sim: Simulator, step_min: int) -> Demand:
        """What the plan expects of the coming ``horizon`` hours, in steps of ``step_min``."""
        return expected_demand(
            self.context.scenario,
            sim.hour_of_week,
            self.horizon,
            step_min,
            int(round(sim.time_min)) % 60,
        )

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        sim = self.simulator
        if sim is None:
            raise ConfigError(
                self.name, "no simulator", "an env's simulator (policy.simulator = env.core.sim)"
            )
        state = plan_state(sim)
        step_min = network_step(sim.step_minutes, self.step_min)
        self.last_plan = plan_lp(
            self.context.scenario,
            state,
            self.demand(sim, step_min),
            self.sources,
            self.targets,
            step_min=step_min,
            rules=Rules.of(sim, self.objective),
        )
        self.last_moves = self.last_plan.moves
        return shares_after(state.parked, self.last_moves)


class FlowOraclePolicy(FlowMPCPolicy):
    """The planning LP against the episode's actual coming clients (``flow_oracle``).

    A perfect-information reference, not a deployable policy: it reads the clients of the coming
    hours from `Simulator.upcoming_requests`, which draws them exactly as the episode would
    anyway, so looking ahead never changes which clients arrive; it draws nothing itself.
    """

    name = "flow_oracle"

    def demand(self, sim: Simulator, step_min: int) -> Demand:
        coming = sim.upcoming_requests(self.horizon * 60 // sim.step_minutes)
        steps = self.horizon * 60 // step_min
        return actual_demand(coming, sim.time_min, sim.n_zones, step_min, steps)


def _episode(
    scenario: Scenario, seed: int | None, weeks: int, start_hour: int, env: dict[str, Any]
) -> tuple[list[Requests], Simulator]:
    """The clients of the run's ``weeks`` weeks, step by step, and its simulator at the start."""
    from savmarl.envs.core import EnvConfig
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.envs.rollout import run_seeds

    check_integer("weeks", weeks, 1)
    config = EnvConfig.build(None, actions="all", start_hour=start_hour, mask_mode="info", **env)
    planner = FleetPlannerParallelEnv(scenario, config)
    planner.reset(seed=run_seeds(seed)[0])
    sim = planner.core.sim
    return sim.upcoming_requests(weeks * HOURS_PER_WEEK * 60 // sim.step_minutes), sim


def episode_clients(
    scenario: Scenario, seed: int | None, weeks: int = 1, start_hour: int = 0, **env: Any
) -> list[Requests]:
    """The clients a run of `savmarl.envs.rollout.run_policy` with this ``seed`` (and the env
    options ``env``) meets, step by step: the planner env reset as the run resets it, its
    demand stream read ahead."""
    return _episode(scenario, seed, weeks, start_hour, env)[0]


def episode_bound(
    scenario: Scenario,
    seed: int | None,
    *,
    weeks: int = 1,
    start_hour: int = 0,
    step_min: int = 20,
    objective: str = COST,
    **env: Any,
) -> Bound:
    """A lower bound on the cost (or, with ``objective="profit"``, minus the profit) of any
    policy run with ``run_policy(..., seed=seed, **env)``.

    ``bound.value`` is at most the simulated total cost of that run's ``weeks`` weeks, whatever
    the policy (docs/baselines.md, "The bound"); the env options ``env`` (its step length,
    matching, patience) are the run's.
    """
    clients, sim = _episode(scenario, seed, weeks, start_hour, env)
    return bound_lp(
        scenario,
        clients,
        start_hour=sim.start_hour,  # the hour of week the episode starts: the env's offset
        # from the scenario's own start hour, added to it
        step_min=step_min,
        rules=Rules.of(sim, check_choice("objective", objective, OBJECTIVES)),
        episode_min=weeks * HOURS_PER_WEEK * 60,
    )


__all__ = [
    "FlowMPCPolicy",
    "FlowOraclePolicy",
    "episode_bound",
    "episode_clients",
    "network_step",
    "plan_state",
]
