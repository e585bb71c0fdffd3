"""Baselines that move counts of idle vehicles, as the rebalancing literature does.

Each decides under ``decision="rebalance"``: it reads the idle (parked) vehicles, the queued
clients and the clock from the env's info, computes how many idle vehicles should leave each
zone for which other zone this step, and hands the env the resulting desired share of the idle
fleet per zone. The env's min-cost flow carries it out along the action table's moves
(`savmarl.envs.decisions`); freed vehicles stay where they drop their clients.

* `FluidLPPolicy` (``lp``): Pavone et al.'s rate-balancing fluid LP for the coming step.
* `SurplusLPPolicy` (``lp_surplus``): idle surplus over the coming step's need, sent to zones
  short of theirs.
* `ParkingLPPolicy` (``lp_parking``): ``lp_surplus``, then what surplus is left parks where
  the fee saved beats the drive.
* `BlockBalancePolicy` (``imbalance``): Fagnant & Kockelman's block balance on idle vehicles.
* `LookaheadPolicy` (``mpc``): receding-horizon planning that simulates the candidate plans
  over the next H hours (in steps) against the demand model; `OraclePolicy` (``oracle``): the
  same, against the actual coming clients, the upper reference a policy is read against, not
  a deployable policy.

A step of ``step_minutes`` (`PolicyContext.step_minutes`) expects that share of its hour's
demand rates (`expected_requests`); windows given in hours (``lp_parking``'s and ``mpc``'s 3)
stay hours, counted in steps. At 60-minute steps every number is the hourly one.

docs/baselines.md states what each sees, what it decides and what it costs per decision.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from savmarl.envs.core import ZONE_PREFIX
from savmarl.envs.decisions import FixedLP, allowed_moves, as_moves, incidence
from savmarl.errors import ConfigError
from savmarl.policies.base import (
    MINUTES_PER_HOUR,
    Policy,
    PolicyContext,
    expected_requests,
    step_clock,
    steps_in_hours,
)
from savmarl.validation import check_integer


def shares_after(idle: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """(n,) the idle fleet's share per zone once ``moves`` (n, n) are made."""
    after = idle - moves.sum(axis=1) + moves.sum(axis=0)
    total = idle.sum()
    return (after / total).astype(np.float32) if total > 0 else np.zeros(len(idle), np.float32)


class BalanceLP:
    """Pavone's rebalancing LP over allowed moves, built once and re-solved each hour.

    minimise ``sum c_e x_e + M sum (u_i + w_i)`` subject to, for every zone i,
    ``out_i - in_i + w_i - u_i = excess_i`` (send the zone's excess, or receive its shortage),
    ``out_i <= idle_i`` and ``in_i - out_i <= free_i`` (parking), ``x, u, w >= 0``. The slacks
    keep it feasible where reach, idle vehicles or parking fall short; ``M`` exceeds any
    move's cost. The matrix is a network matrix and the data whole numbers, so the optimum is
    whole vehicles.
    """

    def __init__(self, n: int, sources: np.ndarray, targets: np.ndarray, cost: np.ndarray):
        from scipy.sparse import coo_array, hstack, identity, vstack

        self.n, self.sources, self.targets = n, sources, targets
        leaving, entering = incidence(n, sources, targets)
        net = leaving - entering
        eye, zero = identity(n, format="coo"), coo_array((n, n))
        matrix = vstack(
            [hstack([net, eye, -eye]),  # out - in + w - u = excess
             hstack([leaving, zero, zero]),  # out <= idle
             hstack([-net, zero, zero])]  # in - out <= free
        )  # fmt: skip
        penalty = 10.0 * (float(cost.max(initial=0.0)) + 1.0)
        self.lp = FixedLP(np.concatenate([cost, np.full(2 * n, penalty)]), matrix)

    def solve(self, excess: np.ndarray, idle: np.ndarray, free: np.ndarray) -> np.ndarray:
        """(n, n) whole vehicles to move."""
        if len(self.sources) == 0:
            return np.zeros((self.n, self.n), np.int64)
        excess = np.asarray(excess, dtype=float)
        lower = np.concatenate([excess, np.full(2 * self.n, -np.inf)])
        upper = np.concatenate([excess, idle, free]).astype(float)
        x = self.lp.solve(lower, upper)
        return as_moves(self.n, self.sources, self.targets, x[: len(self.sources)])


class TransportLP:
    """Send as much surplus as can reach a shortage, at least cost, as whole vehicles.

    maximise the vehicles sent, then minimise their cost: ``min sum (c_e - R) x_e`` with ``R``
    above any move's cost, ``sum_out x <= surplus_i`` and ``sum_in x <= shortage_j``; built
    once over the allowed moves and re-solved each hour (`FixedLP`).
    """

    def __init__(self, n: int, sources: np.ndarray, targets: np.ndarray, cost: np.ndarray):
        from scipy.sparse import vstack

        self.n, self.sources, self.targets = n, sources, targets
        matrix = vstack(incidence(n, sources, targets))  # out <= surplus; in <= shortage
        reward = 10.0 * (float(cost.max(initial=0.0)) + 1.0)
        self.lp = FixedLP(cost - reward, matrix)

    def solve(self, surplus: np.ndarray, shortage: np.ndarray) -> np.ndarray:
        """(n, n) whole vehicles to move."""
        if not ((surplus[self.sources] > 0) & (shortage[self.targets] > 0)).any():
            return np.zeros((self.n, self.n), np.int64)
        x = self.lp.solve(None, np.concatenate([surplus, shortage]))
        return as_moves(self.n, self.sources, self.targets, x)


class _CountPolicy(Policy):
    """What the count-moving baselines share: the state they read and how they answer."""

    decision = "rebalance"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        scenario = context.scenario
        self.sources, self.targets = allowed_moves(context.action_table)
        self._km = scenario.distance_km[self.sources, self.targets]
        self._requests = scenario.demand_per_hour  # (168, n, n) expected requests per hour
        self.step_minutes = context.step_minutes
        self.last_moves = np.zeros((scenario.n_zones, scenario.n_zones), np.int64)
        """(n, n) the moves the last decision asked for."""

    def coming(self, hour: int, minute: int = 0, minutes: int | None = None) -> np.ndarray:
        """(n, n) expected requests over the ``minutes`` (default: one step) from ``minute``
        of hour of week ``hour``."""
        span = self.step_minutes if minutes is None else minutes
        return expected_requests(self._requests, hour, minute, span)

    @staticmethod
    def state(info: Mapping[str, Any]) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """The hour, and per zone the idle vehicles, the queued clients and free spaces."""
        try:
            return (
                int(info["hour_of_week"]),
                np.asarray(info[ZONE_PREFIX + "parked"], np.int64),
                np.asarray(info[ZONE_PREFIX + "queued"], np.int64),
                np.asarray(info[ZONE_PREFIX + "free_parking"], np.int64),
            )
        except KeyError as missing:
            raise ConfigError("info", f"no {missing}", "the info of a savmarl env") from None

    def act(
        self, observation: np.ndarray, action_mask: np.ndarray, info: Mapping[str, Any]
    ) -> np.ndarray:
        _, idle, queued, free = self.state(info)
        hour, minute = step_clock(info, self.step_minutes)
        self.last_moves = self.moves(hour, idle, queued, free, minute)
        return shares_after(idle, self.last_moves)

    def moves(
        self, hour: int, idle: np.ndarray, queued: np.ndarray, free: np.ndarray, minute: int = 0
    ) -> np.ndarray:
        """(n, n) idle vehicles to move from zone i to zone j at the start of the step that
        begins ``minute`` minutes into hour of week ``hour``."""
        raise NotImplementedError


class FluidLPPolicy(_CountPolicy):
    """Pavone et al.'s rate-balancing LP, re-solved every step (``lp``).

    Sees the coming step's expected requests (the scenario's rates), the idle vehicles and
    the free parking. Over the step, zone i gains ``excess_i = arrivals_i - departures_i``
    expected vehicles; the LP sends that excess (rounded to whole vehicles) from zones that
    gain to zones that lose, at least empty km, moving only idle vehicles and never more into
    a zone than it can park (`BalanceLP`).
    """

    name = "lp"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        self._lp = BalanceLP(context.scenario.n_zones, self.sources, self.targets, self._km)

    def moves(self, hour, idle, queued, free, minute=0):
        rates = self.coming(hour, minute)
        excess = np.rint(rates.sum(axis=0) - rates.sum(axis=1))
        return self._lp.solve(excess, idle, free)


class SurplusLPPolicy(_CountPolicy):
    """Idle surplus over the coming step's need, sent where the need is short (``lp_surplus``).

    A zone needs its coming step's expected requests plus its queued clients, rounded up. A
    zone keeps its own need at home; what it has beyond it is surplus, and the LP sends as much
    surplus as can reach the zones short of idle vehicles, each capped by its free parking, at
    least empty km (`TransportLP`).
    """

    name = "lp_surplus"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        self._lp = TransportLP(context.scenario.n_zones, self.sources, self.targets, self._km)

    def moves(self, hour, idle, queued, free, minute=0):
        need = np.ceil(self.coming(hour, minute).sum(axis=1) - 1e-9) + queued
        surplus = np.maximum(idle - need, 0)
        shortage = np.minimum(np.maximum(need - idle, 0), free)
        return self._lp.solve(surplus, shortage)


class ParkingLP:
    """Send surplus idle vehicles to cheaper parking where the fees saved beat the drive.

    ``min sum (c_e - s_e) x_e`` over the allowed moves, where ``c_e`` is the move's energy
    cost and ``s_e`` the parking fee it saves over the hours it is expected to stay parked;
    ``out_i <= surplus_i`` and ``in_i - out_i <= free_i``. Only moves that save (``s_e >
    c_e``) are ever used; built once and re-solved each hour (`FixedLP`).
    """

    def __init__(self, n: int, sources: np.ndarray, targets: np.ndarray, gain: np.ndarray):
        self.n, self.sources, self.targets = n, sources, targets
        leaving, entering = incidence(n, sources, targets)
        from scipy.sparse import vstack

        self.useful = gain > 0
        self.lp = FixedLP(-gain, vstack([leaving, entering - leaving]))

    def solve(self, surplus: np.ndarray, free: np.ndarray) -> np.ndarray:
        """(n, n) whole vehicles to move."""
        if not (self.useful & (surplus[self.sources] > 0)).any():
            return np.zeros((self.n, self.n), np.int64)
        x = self.lp.solve(None, np.concatenate([surplus, free]).astype(float))
        return as_moves(self.n, self.sources, self.targets, x)


class ParkingLPPolicy(SurplusLPPolicy):
    """`SurplusLPPolicy`, then the surplus left over parks where it is cheaper (``lp_parking``).

    A zone keeps at home its expected requests over the coming ``hours`` (default 3) plus its
    queue; the surplus first goes to the zones short of theirs (`TransportLP`), and what is
    left moves to a reachable zone with free parking where the fee saved over ``hours`` hours
    exceeds the move's energy cost (`ParkingLP`). Under ``stay`` a vehicle that drops its
    client where parking is dear stays there, paying, until it is called; this is the simplest
    plan that weighs the fee against the drive.
    """

    name = "lp_parking"

    def __init__(self, context: PolicyContext, *, hours: int = 3) -> None:
        super().__init__(context)
        self.hours = check_integer("hours", hours, 1)
        scenario = context.scenario
        fee = scenario.parking_fee_per_hour
        saved = (fee[self.sources] - fee[self.targets]) * self.hours
        energy = scenario.energy_cost_per_km * self._km
        self._parking = ParkingLP(scenario.n_zones, self.sources, self.targets, saved - energy)

    def moves(self, hour, idle, queued, free, minute=0):
        # the coming ``hours`` hours from the step's start, hour by hour (parts of an hour at
        # the ends when the step starts within one), added as the hourly plan adds them
        window = self.hours * MINUTES_PER_HOUR
        coming, start = [], minute
        for t in range(self.hours + (minute > 0)):
            span = min(window, MINUTES_PER_HOUR - start)
            coming.append(self.coming(hour + t, start, span).sum(axis=1))
            window, start = window - span, 0
        need = np.ceil(np.sum(coming, axis=0) - 1e-9) + queued
        surplus = np.maximum(idle - need, 0)
        shortage = np.minimum(np.maximum(need - idle, 0), free)
        moves = self._lp.solve(surplus, shortage)
        left = surplus - moves.sum(axis=1)
        room = free - moves.sum(axis=0) + moves.sum(axis=1)
        return moves + self._parking.solve(left, room)


class BlockBalancePolicy(_CountPolicy):
    """Fagnant & Kockelman's block balance on idle vehicles, as counts (``imbalance``).

    As in Fagnant's code (docs/baselines.md), run once per decision:

    1. ``balance_b = idle_b - queued_b - share_b * idle_total``, with ``share_b`` the zone's
       share of the coming step's expected requests; positive is surplus.
    2. The threshold is ``max(1, idle_total / 250)``: Fagnant's 5 was for blocks of a
       100-square-mile grid; a floor of 1 keeps a small fleet rebalancing.
    3. Repeatedly take the zone with the largest ``|balance|`` above the threshold; each zone
       pushes once and pulls once. A push sends one vehicle at a time to the reachable zone
       with the lowest balance while that balance is below its own minus 2; a pull takes one
       at a time from the reachable zone with the highest balance while it is above its own
       plus 2 (and the sender has an idle vehicle).
    """

    name = "imbalance"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(context)
        n = context.scenario.n_zones
        self._out = [self.targets[self.sources == i] for i in range(n)]
        self._in = [self.sources[self.targets == i] for i in range(n)]

    def moves(self, hour, idle, queued, free, minute=0):
        n = len(idle)
        moves = np.zeros((n, n), np.int64)
        total = int(idle.sum())
        expected = self.coming(hour, minute).sum(axis=1)
        share = expected / expected.sum() if expected.sum() > 0 else np.full(n, 1.0 / n)
        balance = (idle - queued - share * total).astype(float)
        spare = idle.copy()
        room = free.copy()
        threshold = max(1.0, total / 250.0)
        pushed, pulled = np.zeros(n, bool), np.zeros(n, bool)
        while True:
            done = np.where(balance > 0, pushed, pulled)  # each zone pushes once, pulls once
            open_ = np.flatnonzero((np.abs(balance) > threshold) & ~done)
            if not len(open_):
                return moves
            zone = int(open_[np.argmax(np.abs(balance[open_]))])
            if balance[zone] > 0:
                pushed[zone] = True
                self._push(zone, balance, spare, room, moves)
            else:
                pulled[zone] = True
                self._pull(zone, balance, spare, room, moves)

    def _push(self, zone, balance, spare, room, moves) -> None:
        neighbours = self._out[zone]
        while spare[zone] > 0 and len(neighbours):
            to = int(neighbours[np.argmin(balance[neighbours])])
            if balance[to] >= balance[zone] - 2 or room[to] <= 0:
                return
            self._move(zone, to, balance, spare, room, moves)

    def _pull(self, zone, balance, spare, room, moves) -> None:
        neighbours = self._in[zone]
        while room[zone] > 0 and len(neighbours):
            source = int(neighbours[np.argmax(balance[neighbours])])
            if balance[source] <= balance[zone] + 2 or spare[source] <= 0:
                return
            self._move(source, zone, balance, spare, room, moves)

    @staticmethod
    def _move(source, target, balance, spare, room, moves) -> None:
        moves[source, target] += 1
        balance[source] -= 1
        balance[target] += 1
        spare[source] -= 1
        room[target] -= 1
        room[source] += 1


class LookaheadPolicy(_CountPolicy):
    """Receding-horizon planning against the scenario's demand model (``mpc``).

    Each step it weighs candidate plans of step-start moves: none, and those of ``lp``,
    ``lp_surplus``, ``imbalance`` and ``lp_parking``. It simulates the next ``horizon`` hours
    (default 3, `horizon_steps` steps of the env's length) under each, from a copy of the
    current state, against clients drawn from the scenario's rates with the policy's own
    generator, and carries out the plan of least total cost. This is what an operator who knows
    the demand model, and can simulate it, can do.

    A fluid LP over the horizon, serving clients only from their own zone, was tried first:
    it cost more than ``stay`` on ``atlanta21`` ($0.851M against $0.841M, seed 0), because a
    vehicle serves several clients an hour and the pick-up radius lets neighbours serve; a
    plan that is judged by simulating it avoids both errors of the fluid model.
    """

    name = "mpc"
    needs_what_if = True
    what_if = None
    """``what_if(plans, steps, rng)`` -> the plans' costs, set by the rollout from the env."""

    def __init__(self, context: PolicyContext, *, horizon: int = 3) -> None:
        super().__init__(context)
        self.horizon = check_integer("horizon", horizon, 1)
        """The window in hours."""
        self.horizon_steps = steps_in_hours(self.horizon, context.step_minutes)
        """The window in decision steps: ``horizon`` hours of the env's steps."""
        self.planners = [
            FluidLPPolicy(context),
            SurplusLPPolicy(context),
            BlockBalancePolicy(context),
            ParkingLPPolicy(context),
        ]
        self.last_costs: list[float] = []
        """The candidate plans' simulated costs at the last decision, "no moves" first."""

    def clients(self) -> np.random.Generator | None:
        """Whose clients the plans are simulated against: drawn with the policy's generator."""
        return self.rng

    def moves(self, hour, idle, queued, free, minute=0):
        if self.what_if is None:
            raise ConfigError(
                self.name, "no what-if simulation", "an env that simulates plans (env.core)"
            )
        n = len(idle)
        plans = [np.zeros((n, n), np.int64)]
        plans += [planner.moves(hour, idle, queued, free, minute) for planner in self.planners]
        self.last_costs = self.what_if(plans, self.horizon_steps, self.clients())
        return plans[int(np.argmin(self.last_costs))]  # the first of equal costs: fewest moves


class OraclePolicy(LookaheadPolicy):
    """`LookaheadPolicy` against the episode's actual coming clients (``oracle``).

    A perfect-information reference, not a deployable policy: it sees the clients the
    coming steps will bring, through the env (`Simulator.upcoming_requests`), which draws them
    exactly as it would anyway, so looking ahead never changes which clients arrive. The
    policy itself never touches a random generator. Being judged on the truth, its choice
    each step is at least as good over the horizon as any candidate's, "no moves" included.
    """

    name = "oracle"

    def clients(self) -> np.random.Generator | None:
        return None  # the actual clients


__all__ = [
    "BlockBalancePolicy",
    "FluidLPPolicy",
    "LookaheadPolicy",
    "OraclePolicy",
    "ParkingLP",
    "ParkingLPPolicy",
    "SurplusLPPolicy",
    "BalanceLP",
    "TransportLP",
]
