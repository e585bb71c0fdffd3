"""LP rebalancing in the style of Pavone, Smith, Frazzoli & Rus (2012), re-solved every step.

Each step (an hour at the study's defaults) the policy solves a transportation problem with
HiGHS (`scipy.optimize.linprog`):

* **supply** ``s_i``: the vehicles the coming decision can move in zone i,
  ``info["zone_movable"]`` (parked there now, plus those dropping a client there within
  the step);
* **need** ``d_j``: the coming step's expected requests originating in zone j (the scenario's
  demand rates at that hour of week, times the step's share of the hour) plus the clients
  waiting there now, ``info["zone_waiting"]``;
* **target** ``t_j = d_j * sum(s) / sum(d)``: the movable vehicles shared out in proportion to
  need, so that targets and supply have the same total. The fleet is rarely the size of the
  coming hour's demand, so absolute needs could not all be met, or would leave vehicles
  unassigned; shares can.

The LP, over the pairs (i, j) that zone i may choose this hour (j in i's row of the action
table and allowed by the mask)::

    minimise    sum_ij tt_ij x_ij + M sum_j u_j
    subject to  sum_j x_ij = s_i            every movable vehicle is assigned (staying included)
                sum_i x_ij + u_j >= t_j     every zone gets its target, or records a shortfall
                x_ij >= 0, u_j >= 0

``tt`` is the hour's empty travel time in minutes (the trip times where the scenario has no
empty ones), with staying free (``tt_ii = 0``). Because targets
and supply have the same total, a solution with no shortfall balances every zone exactly.

**Reach.** Under ``"nearest"`` actions a zone reaches only its k nearest zones, and a target may
then be unreachable. The slack ``u_j`` keeps the LP feasible. Its penalty
``M = 2 n max(tt) + 1`` exceeds the travel cost of any rerouting that could reduce it (an
alternating path has at most n forward legs), so slack is used only where no assignment within
reach can meet the target. The shortfall is never hidden: `last_unmet` holds the hour's unmet
target in vehicles and `total_unmet` its sum since `reset`. A solver failure raises
`RuntimeError`; it is never replaced by a silent "stay".

**Hour of week.** The policy reads the hour it decides for from the info,
``info["hour_of_week"]``, at reset as after every step. Given an info without it, it takes the
hour whose demand shares match the observation's, hour 0 (Monday 00:00) when that matches.

**From flows to destinations.** The env gives each zone one destination an hour, which all its
movable vehicles follow, so a split flow cannot be carried out. ``conversion="largest"`` (the
default) sends the zone to the destination with the largest flow, staying included, and stays
on a tie. That choice sends the fewest vehicles where the LP did not send them, and is
deterministic. ``conversion="sample"`` draws the destination with probability proportional to
the flows, from the policy's generator: right on average over hours, wrong more often in any
one hour. Either way a zone whose optimal flow splits loses the minority part. With
"largest" a zone that should send 40% of its vehicles away sends none, and one that should keep
40% keeps none. The LP is also myopic: it balances the coming hour only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.envs.core import ZONE_PREFIX
from savmarl.envs.planner import stay_actions
from savmarl.errors import ConfigError
from savmarl.policies.base import MINUTES_PER_HOUR, Policy, PolicyContext
from savmarl.scenario import HOURS_PER_DAY, HOURS_PER_WEEK

CONVERSIONS = ("largest", "sample")
_SHARE_TOLERANCE = 1e-5  # the observation holds float32 shares


def solve_flows(
    supply: np.ndarray, target: np.ndarray, cost: np.ndarray, allowed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The LP's optimal flows (n, n) and shortfall per zone (n,).

    ``supply`` and ``target`` are (n,) vehicles, ``cost`` (n, n) the cost of one vehicle from i
    to j and ``allowed`` (n, n) bool the pairs that may carry flow; staying (the diagonal) must
    be allowed wherever there is supply.
    """
    # scipy loads only when an LP is solved, not whenever `policies` (and the CLI) is imported
    from scipy.optimize import linprog
    from scipy.sparse import coo_array

    supply = np.asarray(supply, dtype=float)
    target = np.asarray(target, dtype=float)
    n = len(supply)
    pairs = allowed & (supply[:, None] > 0)
    if not np.all(pairs.diagonal()[supply > 0]):
        raise ValueError("solve_flows: staying must be allowed in every zone with supply")
    rows, cols = np.nonzero(pairs)
    n_flows = len(rows)
    demanded = np.flatnonzero(target > 0)
    penalty = 2.0 * n * float(cost.max(initial=0.0)) + 1.0
    c = np.concatenate([cost[rows, cols], np.full(len(demanded), penalty)])
    # every supplied zone's flows add up to its supply
    supplied = np.flatnonzero(supply > 0)
    eq_row = np.searchsorted(supplied, rows)
    a_eq = coo_array(
        (np.ones(n_flows), (eq_row, np.arange(n_flows))), shape=(len(supplied), len(c))
    )
    # -(inflow + slack) <= -target for every zone with a target
    slot = np.full(n, -1)
    slot[demanded] = np.arange(len(demanded))
    into = slot[cols] >= 0
    ub_rows = np.concatenate([slot[cols][into], np.arange(len(demanded))])
    ub_cols = np.concatenate([np.flatnonzero(into), n_flows + np.arange(len(demanded))])
    a_ub = coo_array((-np.ones(len(ub_rows)), (ub_rows, ub_cols)), shape=(len(demanded), len(c)))
    result = linprog(
        c,
        A_ub=a_ub.tocsr() if len(demanded) else None,
        b_ub=-target[demanded] if len(demanded) else None,
        A_eq=a_eq.tocsr(),
        b_eq=supply[supplied],
        bounds=(0, None),
        method="highs",
    )
    if result.status != 0:
        raise RuntimeError(f"lp: HiGHS found no optimal rebalancing ({result.message})")
    flows = np.zeros((n, n))
    flows[rows, cols] = result.x[:n_flows]
    unmet = np.zeros(n)
    unmet[demanded] = result.x[n_flows:]
    return flows, unmet


class LPPolicy(Policy):
    """Hourly LP rebalancing: move the movable vehicles to where the coming hour needs them.

    Args:
        context: the scenario and the action table.
        conversion: ``"largest"`` (each zone follows its largest flow, staying included) or
            ``"sample"`` (a destination drawn in proportion to the flows).
    """

    name = "lp_destination"

    def __init__(self, context: PolicyContext, *, conversion: str = "largest") -> None:
        super().__init__(context)
        if conversion not in CONVERSIONS:
            raise ConfigError("conversion", conversion, f"one of {CONVERSIONS}")
        self.conversion = conversion
        scenario = context.scenario
        self._stay = stay_actions(context.action_table)
        self._expected = scenario.demand_per_hour.sum(axis=2)  # (168, n) requests by origin
        # a step expects its share of the hour's requests (the hour's own at 60 minutes)
        self._per_step = context.step_minutes / MINUTES_PER_HOUR
        totals = self._expected.sum(axis=1, keepdims=True)
        self._shares = np.divide(
            self._expected, totals, out=np.zeros_like(self._expected), where=totals > 0
        )
        self.last_flows: np.ndarray | None = None
        """(n, n) the last hour's optimal flows, in vehicles."""
        self.last_unmet = 0.0
        """Target the last hour's LP could not meet within reach, in vehicles."""
        self.total_unmet = 0.0
        """`last_unmet` summed since `reset`."""

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.last_flows = None
        self.last_unmet = 0.0
        self.total_unmet = 0.0

    def hour_of_week(self, observation: np.ndarray, info: Mapping[str, Any]) -> int:
        """The hour of week the coming decision is for."""
        if "hour_of_week" in info:
            return int(info["hour_of_week"]) % HOURS_PER_WEEK
        # no clock in the info: the hour whose demand shares are the observation's, 0 first
        n = self.context.scenario.n_zones
        error = np.abs(self._shares - np.asarray(observation[:n], dtype=float)).max(axis=1)
        return 0 if error[0] <= _SHARE_TOLERANCE else int(np.argmin(error))

    def targets(self, hour: int, movable: np.ndarray, waiting: np.ndarray) -> np.ndarray:
        """(n,) vehicles each zone should hold: the movable fleet shared out by need (the
        coming step's expected requests and the waiting clients)."""
        expected = self._expected[hour]
        if self._per_step != 1.0:
            expected = expected * self._per_step
        need = expected + waiting
        total_need = need.sum()
        if total_need <= 0:
            return np.zeros(len(need))
        return need * (movable.sum() / total_need)

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        table = self.context.action_table
        n = table.shape[0]
        movable = np.asarray(info[ZONE_PREFIX + "movable"], dtype=float)
        waiting = np.asarray(info[ZONE_PREFIX + "waiting"], dtype=float)
        hour = self.hour_of_week(observation, info)
        target = self.targets(hour, movable, waiting)
        if movable.sum() <= 0 or target.sum() <= 0:
            self.last_flows, self.last_unmet = np.zeros((n, n)), 0.0
            return self._stay.copy()
        allowed = np.zeros((n, n), bool)
        row, col = np.nonzero(action_mask == 1)
        allowed[row, table[row, col]] = True
        allowed[np.arange(n), np.arange(n)] = True  # staying is always possible
        scenario = self.context.scenario
        # a relocation is an empty leg: its own times where the scenario has them
        empty = scenario.empty_travel_time_min
        cost = (scenario.travel_time_min if empty is None else empty)[hour % HOURS_PER_DAY].copy()
        np.fill_diagonal(cost, 0.0)  # staying costs nothing
        flows, unmet = solve_flows(movable, target, cost, allowed)
        self.last_flows, self.last_unmet = flows, float(unmet.sum())
        self.total_unmet += self.last_unmet
        return self._destinations(flows, action_mask)

    def _destinations(self, flows: np.ndarray, action_mask: np.ndarray) -> np.ndarray:
        """One action per zone from the flows (see the module docstring)."""
        table = self.context.action_table
        actions = self._stay.copy()
        for zone in np.flatnonzero(flows.sum(axis=1) > 0):
            # flow along each of the zone's actions; masked actions carry none
            along = np.where(action_mask[zone] == 1, flows[zone, table[zone]], 0.0)
            if along.sum() <= 0:
                continue  # only a caller's mask that forbids staying can leave no flow
            if self.conversion == "sample":
                actions[zone] = self.rng.choice(len(along), p=along / along.sum())
                continue
            best = int(np.argmax(along))  # the first of equal flows: the nearest under "nearest"
            if along[best] > along[self._stay[zone]] + 1e-9:
                actions[zone] = best
        return actions
