"""The flow planners: a time-expanded network LP re-solved every hour (``flow_mpc``,
``flow_oracle``).

At each decision each solves `savmarl.policies.flownet.plan_lp` over the next ``horizon`` hours
(default 3) in steps of ``step_min`` minutes (default 15), from the simulator's current state:
parked vehicles, vehicles on a leg (free where and when it ends), queued clients. ``flow_mpc``
plans against the scenario's expected requests, ``flow_oracle`` against the actual coming
clients, read without changing them (`Simulator.upcoming_requests`). The plan's first hour-start
relocations are carried out under the ``rebalance`` decision: parked vehicles moved as whole
counts along the action table's moves; vehicles freed during the hour stay where they drop
their clients (that decision has no routing), and the next hour's plan moves them if it pays.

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
    Bound,
    Demand,
    Plan,
    PlanState,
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
from savmarl.validation import check_integer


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
    )


class FlowMPCPolicy(_CountPolicy):
    """The planning LP against the scenario's expected requests (``flow_mpc``).

    Deployable: it reads the current state and the demand model, never the coming clients, and
    draws nothing.
    """

    name = "flow_mpc"
    needs_simulator = True
    simulator: Simulator | None = None
    """The env's simulator, set by the rollout (read only, never stepped)."""

    def __init__(self, context: PolicyContext, *, horizon: int = 3, step_min: int = 15) -> None:
        super().__init__(context)
        self.horizon = check_integer("horizon", horizon, 1)
        self.step_min = check_step(step_min)
        self.last_plan: Plan | None = None
        """The plan of the last decision."""

    def demand(self, sim: Simulator) -> Demand:
        """What the plan expects of the coming hours."""
        return expected_demand(self.context.scenario, sim.hour_of_week, self.horizon, self.step_min)

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        sim = self.simulator
        if sim is None:
            raise ConfigError(
                self.name, "no simulator", "an env's simulator (policy.simulator = env.core.sim)"
            )
        state = plan_state(sim)
        self.last_plan = plan_lp(
            self.context.scenario,
            state,
            self.demand(sim),
            self.sources,
            self.targets,
            step_min=self.step_min,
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

    def demand(self, sim: Simulator) -> Demand:
        hours = sim.upcoming_requests(self.horizon)
        return actual_demand(hours, sim.time_min, sim.n_zones, self.step_min)


def episode_clients(
    scenario: Scenario, seed: int | None, weeks: int = 1, start_hour: int = 0
) -> list[Requests]:
    """The clients a run of `savmarl.envs.rollout.run_policy` with this ``seed`` meets, hour by
    hour: the planner env reset as the run resets it, its demand stream read ahead."""
    from savmarl.envs.core import EnvConfig
    from savmarl.envs.parallel import FleetPlannerParallelEnv
    from savmarl.envs.rollout import run_seeds

    check_integer("weeks", weeks, 1)
    env = FleetPlannerParallelEnv(
        scenario, EnvConfig(actions="all", start_hour=start_hour, mask_mode="info")
    )
    env.reset(seed=run_seeds(seed)[0])
    return env.core.sim.upcoming_requests(weeks * HOURS_PER_WEEK)


def episode_bound(
    scenario: Scenario,
    seed: int | None,
    *,
    weeks: int = 1,
    start_hour: int = 0,
    step_min: int = 20,
) -> Bound:
    """A lower bound on the cost of any policy run with ``run_policy(..., seed=seed)``.

    ``bound.value`` is at most the simulated total cost of that run's ``weeks`` weeks, whatever
    the policy (docs/baselines.md, "The bound").
    """
    hours = episode_clients(scenario, seed, weeks, start_hour)
    return bound_lp(scenario, hours, start_hour=start_hour, step_min=step_min)


__all__ = [
    "FlowMPCPolicy",
    "FlowOraclePolicy",
    "episode_bound",
    "episode_clients",
    "plan_state",
]
