"""Time-expanded network LPs of the fleet: the flow planners' model and the episode's bound.

Nodes are (zone, step), a step being ``step_min`` minutes. Continuous flows carry vehicles that
park, relocate, serve clients (from their own zone, or any zone within the pick-up radius under
the simulator's ``"radius"`` matching) and carry them to their destinations; clients wait in
queues until a vehicle is dispatched to them, or are lost once their patience runs out. The
objective is the simulator's own dollars (`Rules.objective`): its total cost (value of time x
wait, energy cost x empty km and parking fees) or its profit (fares of the clients picked up,
less the vehicles' driving minutes, empty km and parking). docs/baselines.md ("The flow
planners" and "The bound") states every variable, constraint and approximation.

* `plan_lp` is what ``flow_oracle`` and ``flow_mpc`` solve at every decision over the next few
  hours, from the simulator's current state (`PlanState`). It is a model of the simulator, with
  its approximations, and its first decision's relocations are carried out.
* `bound_lp` is the same network over a whole episode with perfect information, relaxed so that
  its optimum is at most the simulated cost of any policy on that episode.

This module imports neither torch nor gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_array

from savmarl.envs.decisions import quiet_highs
from savmarl.errors import ConfigError, SavmarlError
from savmarl.scenario import HOURS_PER_DAY, HOURS_PER_WEEK, Scenario
from savmarl.sim import Requests, Simulator
from savmarl.vocabulary import MATCHINGS, PATIENCES


class _Builder:
    """Columns, rows and nonzeros of an LP, added in vectorised blocks, solved by HiGHS."""

    def __init__(self) -> None:
        self.n_cols = 0
        self.n_rows = 0
        self._cost: list[np.ndarray] = []
        self._upper: list[np.ndarray] = []
        self._lower_row: list[np.ndarray] = []
        self._upper_row: list[np.ndarray] = []
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._vals: list[np.ndarray] = []

    def columns(self, cost, upper=np.inf) -> np.ndarray:
        """Add ``len(cost)`` columns ``0 <= x <= upper``; returns their indices."""
        cost = np.asarray(cost, dtype=np.float64).reshape(-1)
        index = np.arange(self.n_cols, self.n_cols + len(cost))
        self.n_cols += len(cost)
        self._cost.append(cost)
        self._upper.append(np.broadcast_to(np.asarray(upper, np.float64), cost.shape).copy())
        return index

    def rows(self, lower, upper) -> np.ndarray:
        """Add rows ``lower <= a x <= upper``; returns their indices."""
        lower = np.asarray(lower, dtype=np.float64).reshape(-1)
        upper = np.broadcast_to(np.asarray(upper, np.float64), lower.shape).copy()
        index = np.arange(self.n_rows, self.n_rows + len(lower))
        self.n_rows += len(lower)
        self._lower_row.append(lower)
        self._upper_row.append(upper)
        return index

    def entries(self, rows, cols, vals) -> None:
        """Add nonzeros (duplicates add up)."""
        rows, cols = np.asarray(rows).reshape(-1), np.asarray(cols).reshape(-1)
        vals = np.broadcast_to(np.asarray(vals, np.float64), rows.shape).reshape(-1)
        self._rows.append(rows)
        self._cols.append(cols)
        self._vals.append(vals)

    def solve(
        self, *, method: str = "simplex", crossover: bool = True, log_file: str = ""
    ) -> tuple[np.ndarray, float]:
        """The optimal columns and the optimal objective.

        ``crossover=False`` stops the interior point method at its optimal interior point
        (objective within its tolerance of the optimum) rather than a vertex; ``log_file``
        receives HiGHS's log.
        """
        import highspy

        cat = np.concatenate
        matrix = coo_array(
            (cat(self._vals), (cat(self._rows), cat(self._cols))),
            shape=(self.n_rows, self.n_cols),
        ).tocsc()
        matrix.sum_duplicates()
        solver = quiet_highs()
        solver.setOptionValue("solver", method)
        if not crossover:
            solver.setOptionValue("run_crossover", "off")
        if log_file:
            solver.setOptionValue("output_flag", True)
            solver.setOptionValue("log_to_console", False)
            solver.setOptionValue("log_file", log_file)
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = self.n_cols, self.n_rows
        lp.col_cost_ = cat(self._cost)
        lp.col_lower_ = np.zeros(self.n_cols)
        upper = cat(self._upper)
        lp.col_upper_ = np.where(np.isfinite(upper), upper, highspy.kHighsInf)
        inf = highspy.kHighsInf
        lower_row, upper_row = cat(self._lower_row), cat(self._upper_row)
        lp.row_lower_ = np.where(np.isfinite(lower_row), lower_row, -inf)
        lp.row_upper_ = np.where(np.isfinite(upper_row), upper_row, inf)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = matrix.indptr
        lp.a_matrix_.index_ = matrix.indices
        lp.a_matrix_.value_ = matrix.data
        solver.passModel(lp)
        solver.run()
        if solver.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            status = solver.modelStatusToString(solver.getModelStatus())
            raise SavmarlError(f"flow LP: HiGHS found no optimum ({status})")
        return np.asarray(solver.getSolution().col_value), float(
            solver.getInfo().objective_function_value
        )


def check_step(step_min: int) -> int:
    """A step length in minutes that divides the hour."""
    if not isinstance(step_min, (int, np.integer)) or step_min < 1 or 60 % step_min:
        raise ConfigError("step_min", step_min, "a divisor of 60 minutes (1, 2, 3, 4, 5, 6, "
                          "10, 12, 15, 20, 30 or 60)")  # fmt: skip
    return int(step_min)


OBJECTIVES = ("cost", "profit")
"""What a network minimises: the simulator's total cost, or minus its profit."""
COST, PROFIT = OBJECTIVES


@dataclass(frozen=True)
class Rules:
    """The simulator's rules a network follows, and what it minimises.

    ``decision_min`` is the simulator's step (`Simulator.step_minutes`): relocations leave at
    its starts, and under ``patience="step"`` a client is lost at the end of the step they
    requested in. ``matching`` and ``patience`` are the simulator's options of the same names;
    ``objective`` one of `OBJECTIVES` (``"profit"`` needs a scenario with fares).
    """

    decision_min: int = 60
    matching: str = "radius"
    patience: str = "scenario"
    objective: str = COST

    def __post_init__(self) -> None:
        check_step(self.decision_min)
        if self.matching not in MATCHINGS:
            raise ConfigError("matching", self.matching, f"one of {', '.join(MATCHINGS)}")
        if self.patience not in PATIENCES:
            raise ConfigError("patience", self.patience, f"one of {', '.join(PATIENCES)}")
        if self.objective not in OBJECTIVES:
            raise ConfigError("objective", self.objective, f"one of {', '.join(OBJECTIVES)}")

    @classmethod
    def of(cls, sim: Simulator, objective: str = COST) -> Rules:
        """The rules ``sim`` runs under."""
        return cls(sim.step_minutes, sim.matching, sim.patience, objective)

    @property
    def zone_matching(self) -> bool:
        """Clients are served only from their own zone."""
        return self.matching == MATCHINGS[1]

    @property
    def step_patience(self) -> bool:
        """Clients are lost at the end of the step they requested in."""
        return self.patience == PATIENCES[1]

    def check(self, scenario: Scenario, step_min: int) -> None:
        """Refuse a network step that does not divide the decision step, and a profit
        objective on a scenario without fares."""
        if self.decision_min % step_min:
            raise ConfigError(
                "step_min",
                step_min,
                f"a divisor of the simulator's {self.decision_min}-minute step",
            )
        if self.objective == PROFIT and scenario.fare_per_trip is None:
            raise ConfigError(
                "objective", PROFIT, f"'cost': scenario {scenario.name!r} has no fares"
            )


def empty_times(scenario: Scenario) -> np.ndarray:
    """(24, n, n) minutes of an empty leg by hour of day: the scenario's own, or its trips'."""
    empty = scenario.empty_travel_time_min
    return scenario.travel_time_min if empty is None else empty


# ---------------------------------------------------------------- the planners' model
@dataclass(frozen=True)
class PlanState:
    """What the planning LP starts from, read off the simulator between steps.

    Times are minutes from now (the decision's start). Vehicles on a leg become free at
    their leg's end zone and time: idle ones (relocating or cruising), those with a client on
    board, and those driving to a pick-up (at their client's destination, a trip later).
    """

    hour_of_week: int
    parked: np.ndarray
    """(n,) vehicles parked per zone."""
    free_zone: np.ndarray
    """Where each vehicle on a leg becomes free."""
    free_at: np.ndarray
    """When, in minutes from now."""
    queued_origin: np.ndarray
    """Each queued client's origin, destination, value of time ($/h) and minutes waited."""
    queued_destination: np.ndarray
    queued_vot: np.ndarray
    queued_waited: np.ndarray
    minute_of_hour: int = 0
    """Minutes into ``hour_of_week`` at which the decision is taken (0 with hourly steps)."""


@dataclass(frozen=True)
class Demand:
    """The clients a plan expects, per step: counts by origin and destination and their mean
    value of time; from the actual coming clients (`actual_demand`) or the rates
    (`expected_demand`)."""

    counts: np.ndarray
    """(T, n, n) clients requesting in each step, by origin and destination."""
    vot: np.ndarray
    """(T, n) mean value of time of each step's clients by origin, $/h."""


def actual_demand(
    coming: list[Requests], t0: float, n: int, step_min: int, steps: int | None = None
) -> Demand:
    """The coming clients (the simulator's steps' or hours' `Requests`, from time ``t0`` on)
    binned into ``steps`` network steps (by default, the hours' worth) by request time, origin
    and destination."""
    if steps is None:
        steps = len(coming) * 60 // step_min
    counts = np.zeros((steps, n, n))
    vot_sum = np.zeros((steps, n))
    for requests in coming:
        step = np.minimum(((requests.time - t0) // step_min).astype(np.int64), steps - 1)
        np.add.at(counts, (step, requests.origin, requests.destination), 1.0)
        np.add.at(vot_sum, (step, requests.origin), requests.value_of_time)
    origins = counts.sum(axis=2)
    return Demand(
        counts, np.divide(vot_sum, origins, out=np.zeros_like(vot_sum), where=origins > 0)
    )


def expected_demand(
    scenario: Scenario, hour_of_week: int, hours: int, step_min: int, minute_of_hour: int = 0
) -> Demand:
    """The scenario's expected requests of the coming ``hours`` hours from ``minute_of_hour``
    minutes into ``hour_of_week``, each hour's spread evenly over its steps."""
    per_hour = 60 // step_min
    steps = hours * per_hour
    of_week = (hour_of_week + (minute_of_hour + step_min * np.arange(steps)) // 60) % HOURS_PER_WEEK
    rates = scenario.demand_per_hour[of_week] / per_hour
    vot = np.full(rates.shape[:2], scenario.value_of_time.mean)
    return Demand(rates, vot)


@dataclass(frozen=True)
class Plan:
    """A solved planning LP."""

    moves: np.ndarray
    """(n, n) whole parked vehicles to move at the decision's start."""
    flows: np.ndarray
    """(n, n) the LP's fractional decision-start relocations."""
    objective: float
    """The LP's optimum, $, less the constant waits it cannot change."""


def plan_lp(
    scenario: Scenario,
    state: PlanState,
    demand: Demand,
    sources: np.ndarray,
    targets: np.ndarray,
    *,
    step_min: int = 15,
    rules: Rules = Rules(),
) -> Plan:
    """Solve the planning network from ``state`` against ``demand`` and return its first moves.

    Relocations leave only at decision starts (every ``rules.decision_min`` minutes) and only
    parked vehicles move (as the ``rebalance`` decision does), along the allowed moves
    ``sources[e] -> targets[e]``. Between decisions, vehicles park (within each zone's spaces),
    are dispatched to clients, or overflow (cruise) at a price. Under the cost objective a
    client served ``s`` steps after their request step waits ``s`` steps plus the pick-up leg,
    and one still unserved once their patience has run out is lost, having waited it all,
    which is what the simulator books; under the profit objective a served client earns their
    fare and a lost one nothing. docs/baselines.md lists the approximations.
    """
    n = scenario.n_zones
    step_min = check_step(step_min)
    rules.check(scenario, step_min)
    profit = rules.objective == PROFIT
    steps = demand.counts.shape[0]
    per_hour = 60 // step_min
    per_decision = rules.decision_min // step_min
    dt_h = step_min / 60.0
    minutes = state.minute_of_hour + step_min * np.arange(steps)
    hours = (state.hour_of_week + minutes // 60) % HOURS_PER_DAY
    tt = scenario.travel_time_min[hours]  # (T, n, n): trips planned in each step's hour
    ett = empty_times(scenario)[hours]  # empty legs: pick-ups, relocations
    km = scenario.distance_km
    gas = scenario.energy_cost_per_km
    fee = scenario.parking_fee_per_hour
    per_min = scenario.vehicle_cost_per_min if profit else 0.0  # weighed by profit alone
    b = _Builder()
    exo = np.zeros((steps, n))
    exo[0] += state.parked
    due = state.free_at < steps * step_min
    at = (np.maximum(state.free_at[due], 0.0) // step_min).astype(np.int64)
    np.add.at(exo, (at, state.free_zone[due]), 1.0)
    # vehicle balance of node (t, z): what enters - what leaves = - what is there anyway
    node = b.rows(-exo.reshape(-1), -exo.reshape(-1)).reshape(steps, n)

    # parking carry (t -> t+1) within spaces; overflow carry at a cruising price
    park = b.columns(np.tile(fee * dt_h, steps), np.tile(scenario.parking_spaces, steps))
    nearest_km = np.where(np.eye(n, dtype=bool), np.inf, km).min(axis=1)
    nearest_km = np.where(np.isfinite(nearest_km), nearest_km, km.diagonal())
    cruise = gas * nearest_km * per_hour * dt_h + fee.max() * dt_h
    if profit:
        cruise = cruise + per_min * step_min  # a cruising vehicle drives the whole step
    over = b.columns(np.tile(cruise, steps))
    _carry(b, node, park, steps, n)
    _carry(b, node, over, steps, n)

    # decision-start relocations of parked vehicles along the allowed moves
    flows = np.zeros((n, n))
    starts = np.arange(0, steps, per_decision)
    m = len(sources)
    if m:
        t_e = np.repeat(starts, m)
        i_e, j_e = np.tile(sources, len(starts)), np.tile(targets, len(starts))
        reloc = b.columns(gas * km[i_e, j_e] + per_min * ett[t_e, i_e, j_e])
        arrive = t_e + np.rint(ett[t_e, i_e, j_e] / step_min).astype(np.int64)
        b.entries(node[t_e, i_e], reloc, -1.0)
        inside = arrive < steps
        b.entries(node[arrive[inside], j_e[inside]], reloc[inside], 1.0)
        # a zone sends at most the vehicles parked there at the decision's start: now, the
        # parked ones; later, those parked through the step before
        bound = np.zeros((len(starts), n))
        bound[0] = state.parked
        cap = b.rows(np.full(bound.size, -np.inf), bound.reshape(-1)).reshape(len(starts), n)
        b.entries(cap[np.repeat(np.arange(len(starts)), m), i_e], reloc, 1.0)
        park_tz = park.reshape(steps, n)
        later = np.flatnonzero(starts > 0)
        b.entries(cap[later].reshape(-1), park_tz[starts[later] - 1].reshape(-1), -1.0)

    # dispatch from zone z to a client at o (within the radius, or o itself under zone
    # matching); the pick-up leg's km, and its wait or its driving minutes
    vot_all = demand.vot[demand.vot > 0]
    mean_vot = float(vot_all.mean()) if vot_all.size else scenario.value_of_time.mean
    within = ett <= scenario.max_pickup_min
    if rules.zone_matching:
        within &= np.eye(n, dtype=bool)  # a vehicle serves its own zone's clients only
    reach_t, reach_z, reach_o = np.nonzero(within)
    leg = ett[reach_t, reach_z, reach_o]
    dispatch = b.columns(
        gas * km[reach_z, reach_o] + (per_min * leg if profit else mean_vot * leg / 60)
    )
    b.entries(node[reach_t, reach_z], dispatch, -1.0)
    # a vehicle from another zone is busy for its longer leg: it frees at the destination
    # `late` steps after one from the client's own zone would (0 wherever the leg is shorter
    # than half a step beyond the own zone's, as at hourly steps)
    own_leg = ett[reach_t, reach_o, reach_o]
    late = np.maximum(np.rint((leg - own_leg) / step_min), 0).astype(np.int64)
    lates = int(late.max()) + 1 if late.size else 1
    # dispatched = served, by (t, o, steps late)
    pickup = b.rows(np.zeros(steps * n * lates), 0.0).reshape(steps, n, lates)
    b.entries(pickup[reach_t, reach_o, late], dispatch, 1.0)

    # cohorts of clients: those queued now, and each step's new ones, by origin
    cohorts = _cohorts(scenario, state, demand, step_min, rules)
    c_first, c_last = cohorts["first"], cohorts["last"]
    c_size, c_mix, c_vot, c_origin = (
        cohorts["size"],
        cohorts["mix"],
        cohorts["vot"],
        cohorts["origin"],
    )
    width = c_last - c_first + 1
    ci = np.repeat(np.arange(len(c_first)), width)
    st = c_first[ci] + _ranges(width)
    # one serve column per cohort, step and lateness of the vehicle that serves it
    ci, st = np.repeat(ci, lates), np.repeat(st, lates)
    lag = np.tile(np.arange(lates), len(st) // lates)
    o_s = c_origin[ci]
    frac = c_mix[ci]
    if profit:
        # serving at step st earns the fares of the hour it picks up in, less the ride's minutes
        margin = scenario.fare_per_trip[hours[st], o_s] - per_min * tt[st, o_s]
        serve = b.columns(-(frac * margin).sum(axis=1))
    else:
        # serving at step st saves the waits of the steps from st to the cohort's last
        serve = b.columns(-c_vot[ci] * dt_h * (c_last[ci] - st + 1))
    size_rows = b.rows(np.full(len(c_first), -np.inf), c_size)
    b.entries(size_rows[ci], serve, 1.0)
    b.entries(pickup[st, o_s, lag], serve, -1.0)
    # the served ride to their destinations: each cohort's destination mix
    dests = np.arange(n)
    ride = np.rint((ett[st, o_s, o_s][:, None] + tt[st[:, None], o_s[:, None], dests]) / step_min)
    arrive = st[:, None] + lag[:, None] + np.maximum(ride.astype(np.int64), 1)
    keep = (arrive < steps) & (frac > 0)
    s_idx = np.broadcast_to(serve[:, None], frac.shape)
    b.entries(node[arrive[keep], np.broadcast_to(dests, frac.shape)[keep]], s_idx[keep], frac[keep])

    # the interior point method (with crossover, so a vertex) is steadier here than the dual
    # simplex, which took several times longer on some peak hours of manhattan61
    x, objective = b.solve(method="ipm")
    if m:
        first_moves = x[reloc[:m]]
        np.add.at(flows, (sources, targets), first_moves)
    return Plan(whole_moves(flows, state.parked), flows, objective)


def _carry(b: _Builder, node: np.ndarray, carry: np.ndarray, steps: int, n: int) -> None:
    """Carry columns (t, z) leave node (t, z) and enter node (t + 1, z)."""
    c = carry.reshape(steps, n)
    b.entries(node.reshape(-1), c.reshape(-1), -1.0)
    b.entries(node[1:].reshape(-1), c[:-1].reshape(-1), 1.0)


def _ranges(width: np.ndarray) -> np.ndarray:
    """0..w-1 for each w, concatenated."""
    total = int(width.sum())
    starts = np.repeat(np.cumsum(width) - width, width)
    return np.arange(total) - starts


def _cohorts(
    scenario: Scenario, state: PlanState, demand: Demand, step_min: int, rules: Rules
) -> dict:
    """Client cohorts: origin, first and last servable step, size, destination mix, vot.

    A cohort is servable from its first step to its last: for as many steps as the scenario's
    patience lasts, or (``patience="step"``) to the end of the simulator's step it requested in.
    """
    n = scenario.n_zones
    steps = demand.counts.shape[0]
    per_decision = rules.decision_min // step_min
    patience = float(scenario.max_wait_min)
    firsts, lasts, sizes, mixes, vots, origins = [], [], [], [], [], []
    # queued now: grouped by origin and the steps of patience they have left
    if len(state.queued_origin):
        if rules.step_patience:  # only those of a step under way: the rest of the step
            last = np.full(len(state.queued_origin), min(per_decision, steps) - 1)
        else:
            left = np.maximum(patience - state.queued_waited, 0.0)
            last = np.minimum(np.ceil(left / step_min).astype(np.int64) - 1, steps - 1)
            last = np.maximum(last, 0)
        key = state.queued_origin * (steps + 1) + last
        for k in np.unique(key):
            pick = key == k
            o, lk = divmod(int(k), steps + 1)
            mix = np.bincount(state.queued_destination[pick], minlength=n).astype(float)
            firsts.append(0)
            lasts.append(lk)
            sizes.append(float(pick.sum()))
            mixes.append(mix / mix.sum())
            vots.append(float(state.queued_vot[pick].mean()))
            origins.append(o)
    origin_counts = demand.counts.sum(axis=2)  # (T, n)
    t_idx, o_idx = np.nonzero(origin_counts > 0)
    firsts.extend(t_idx.tolist())
    if rules.step_patience:
        last_new = (t_idx // per_decision + 1) * per_decision - 1
    else:
        last_new = t_idx + max(1, math.ceil(patience / step_min)) - 1
    lasts.extend(np.minimum(last_new, steps - 1).tolist())
    sizes.extend(origin_counts[t_idx, o_idx].tolist())
    mix = demand.counts[t_idx, o_idx] / origin_counts[t_idx, o_idx][:, None]
    mixes.extend(list(mix))
    vots.extend(demand.vot[t_idx, o_idx].tolist())
    origins.extend(o_idx.tolist())
    return {
        "first": np.asarray(firsts, np.int64),
        "last": np.asarray(lasts, np.int64),
        "size": np.asarray(sizes, float),
        "mix": np.asarray(mixes, float).reshape(-1, n),
        "vot": np.asarray(vots, float),
        "origin": np.asarray(origins, np.int64),
    }


def whole_moves(flows: np.ndarray, parked: np.ndarray) -> np.ndarray:
    """(n, n) whole vehicles from fractional flows: rounded, never more than a zone holds."""
    moves = np.rint(flows).astype(np.int64)
    np.fill_diagonal(moves, 0)
    moves = np.maximum(moves, 0)
    for i in np.flatnonzero(moves.sum(axis=1) > parked):
        # too many after rounding: take back from the smallest fractional flows first
        while moves[i].sum() > parked[i]:
            j = int(np.argmin(np.where(moves[i] > 0, flows[i], np.inf)))
            moves[i, j] -= 1
    return moves


# ---------------------------------------------------------------- the episode's bound
@dataclass(frozen=True)
class Bound:
    """A lower bound on any policy's simulated cost of one episode."""

    value: float
    """The bound, $: the LP's optimum plus the waits no policy can avoid (under the profit
    objective: the LP's optimum, the costs and the lost fares, less every client's fare)."""
    unavoidable_wait: float
    """Of which: every client's shortest possible wait, at their own value of time, $."""
    step_min: int
    columns: int
    rows: int
    seconds: float
    """The LP's build and solve time (process CPU seconds)."""
    fares_at_most: float = 0.0
    """Under the profit objective, every client's fare at most, $ (the bound is minus these
    plus what the LP books); 0 under the cost objective."""


def bound_lp(
    scenario: Scenario,
    hours: list[Requests],
    *,
    start_hour: int = 0,
    step_min: int = 20,
    rules: Rules = Rules(),
    episode_min: float | None = None,
    log_file: str = "",
) -> Bound:
    """The network over a whole episode with perfect information, relaxed to a lower bound.

    ``hours`` are the episode's clients, step by step (or hour by hour) from its start
    (``start_hour`` of the week), and ``episode_min`` its length in minutes (by default
    ``len(hours)`` of ``rules.decision_min``-minute steps); the bound holds for every policy
    that meets exactly these clients, from the scenario's initial fleet, under ``rules``. Under
    the profit objective it bounds minus the profit. docs/baselines.md ("The bound") lists each
    relaxation and why it keeps the bound.
    """
    import time

    started = time.process_time()
    step_min = check_step(step_min)
    rules.check(scenario, 1)
    profit = rules.objective == PROFIT
    n = scenario.n_zones
    dt = float(step_min)
    if episode_min is None:
        episode_min = len(hours) * rules.decision_min
    steps = math.ceil(episode_min / step_min)
    t_end = float(episode_min)
    tt_all = scenario.travel_time_min  # trips
    ett_all = empty_times(scenario)  # empty legs
    km = scenario.distance_km
    gas = scenario.energy_cost_per_km
    fee = scenario.parking_fee_per_hour
    per_min = scenario.vehicle_cost_per_min if profit else 0.0
    minute = start_hour * 60 + np.arange(steps) * dt
    hour = (minute // 60).astype(np.int64) % HOURS_PER_DAY
    t_idx = np.arange(steps)
    tt_min = ett_all.min(axis=0)
    tt_max = ett_all.max(axis=0)
    # the minutes left after step t; the share of a leg's km booked before the episode ends,
    # at least, and its driving minutes booked at least
    left = np.maximum(t_end - (t_idx + 1) * dt, 0.0)

    def booked(t, i, j):
        return np.minimum(1.0, left[t] / tt_max[i, j])

    def driven(t, minutes):
        return per_min * np.minimum(minutes, left[t])

    # ---- the clients
    time_ = np.concatenate([h.time for h in hours])  # minutes since the start
    origin = np.concatenate([h.origin for h in hours])
    destination = np.concatenate([h.destination for h in hours])
    vot = np.concatenate([h.value_of_time for h in hours])
    radius = float(scenario.max_pickup_min)
    reach = tt_min <= radius  # (z, o): a vehicle in z can ever pick up in o
    reach_min = min(radius, float(ett_all.max()))  # the longest pick-up
    if rules.zone_matching:
        reach &= np.eye(n, dtype=bool)  # a vehicle picks up in its own zone only
        reach_min = min(radius, float(np.diagonal(ett_all, axis1=1, axis2=2).max()))
    tau_o = np.where(reach, tt_min, np.inf).min(axis=0)  # the shortest pick-up into o
    if rules.step_patience:  # lost at the end of the simulator's step they requested in
        s_min = float(rules.decision_min)
        patience_of = (np.floor(time_ / s_min) + 1) * s_min - time_
    else:
        patience_of = np.full(len(time_), float(scenario.max_wait_min))
    patience = float(scenario.max_wait_min)
    shortest = np.minimum(np.minimum(tau_o[origin], t_end - time_), patience_of)
    unavoidable = 0.0 if profit else float((vot * shortest).sum() / 60.0)
    e_min = float(vot.min()) if len(vot) and not profit else 0.0
    step_of = np.minimum((time_ // dt).astype(np.int64), steps - 1)
    counts = np.zeros((steps, n, n))
    np.add.at(counts, (step_of, origin, destination), 1.0)
    pair = origin * n + destination
    e_pair = np.full(n * n, np.inf)
    np.minimum.at(e_pair, pair, vot)
    first = np.full(n * n, steps)
    np.minimum.at(first, pair, step_of)
    classes = np.flatnonzero(first < steps)
    c_o, c_d = classes // n, classes % n
    c_first = first[classes]
    c_e = np.zeros(len(classes)) if profit else e_pair[classes]

    b = _Builder()
    exo = np.zeros((steps, n))
    exo[0] = scenario.initial_vehicles
    pool = b.rows(-exo.reshape(-1), -exo.reshape(-1)).reshape(steps, n)
    # fresh arrivals may wait one step unparked (F1), and those a second one (F2); after that a
    # vehicle that waits parks: a leg rounded down ends up to a step early, and its end and the
    # next start may fall anywhere in their steps, so a vehicle parked c - b minutes is parked
    # through at least (its LP wait - 2) whole steps, and those steps it is truly parked
    f1 = b.columns(np.zeros(steps * n))
    f2_upper = np.ones((steps, n)) * np.inf
    f2_upper[0] = 0.0
    f2 = b.columns(np.zeros(steps * n), f2_upper.reshape(-1))
    park = b.columns(np.tile(fee * dt / 60.0, steps), np.tile(scenario.parking_spaces, steps))
    for carry in (f1, f2, park):
        _carry(b, pool, carry, steps, n)
    fresh = b.rows(np.full(steps * n, -np.inf), exo.reshape(-1)).reshape(steps, n)
    b.entries(fresh.reshape(-1), f1, 1.0)  # F1 - (fresh arrivals) <= initial vehicles
    second = b.rows(np.full(steps * n, -np.inf), 0.0).reshape(steps, n)
    b.entries(second.reshape(-1), f2, 1.0)  # F2(t) <= F1(t - 1)
    b.entries(second[1:].reshape(-1), f1.reshape(steps, n)[:-1].reshape(-1), -1.0)

    def arrive(cols, t_arr, zone, weight=1.0):
        inside = t_arr < steps
        w = np.broadcast_to(np.asarray(weight, float), cols.shape)[inside]
        b.entries(pool[t_arr[inside], zone[inside]], cols[inside], w)
        b.entries(fresh[t_arr[inside], zone[inside]], cols[inside], -w)

    # relocations and cruises: any zone to any other, at every step, legs rounded down
    i_r, j_r = np.nonzero(~np.eye(n, dtype=bool))
    t_r = np.repeat(t_idx, len(i_r))
    i_r, j_r = np.tile(i_r, steps), np.tile(j_r, steps)
    leg = ett_all[hour[t_r], i_r, j_r]
    reloc = b.columns(gas * km[i_r, j_r] * booked(t_r, i_r, j_r) + driven(t_r, leg))
    b.entries(pool[t_r, i_r], reloc, -1.0)
    arrive(reloc, t_r + (leg // dt).astype(np.int64), j_r)
    del i_r, j_r, t_r, leg

    # dispatch from z to a client in o: the pick-up's km and its wait beyond o's shortest
    z_d, o_d = np.nonzero(reach)
    t_d = np.repeat(t_idx, len(z_d))
    z_d, o_d = np.tile(z_d, steps), np.tile(o_d, steps)
    surely_done = (t_d + 1) * dt + tt_max[z_d, o_d] <= t_end  # picked up before the end
    extra = np.where(surely_done, e_min * (tt_min[z_d, o_d] - tau_o[o_d]) / 60.0, 0.0)
    dispatch = b.columns(
        gas * km[z_d, o_d] * booked(t_d, z_d, o_d) + extra + driven(t_d, tt_min[z_d, o_d])
    )
    b.entries(pool[t_d, z_d], dispatch, -1.0)
    pickup = b.rows(np.zeros(steps * n), 0.0).reshape(steps, n)  # dispatched = served
    b.entries(pickup[t_d, o_d], dispatch, 1.0)
    del z_d, o_d, t_d

    # each origin-destination pair's clients: served, carried in the queue, or never served
    width = steps - c_first
    ci = np.repeat(np.arange(len(classes)), width)
    st = c_first[ci] + _ranges(width)
    o_s, d_s = c_o[ci], c_d[ci]
    arrivals = counts[st, o_s, d_s]
    balance = b.rows(arrivals, arrivals)  # w(t) - w(t-1) + S(t) + U(t) = A(t)
    # the ride: after at least the shortest pick-up and the trip in any hour it may start in
    last_hour = ((start_hour * 60 + (st + 1) * dt + reach_min) // 60).astype(np.int64)
    ride = np.full(len(st), np.inf)
    for k in range(int((last_hour - (minute[st] // 60).astype(np.int64)).max()) + 1):
        h = (minute[st] // 60).astype(np.int64) + k
        ok = h <= last_hour
        ride = np.where(ok, np.minimum(ride, tt_all[h % HOURS_PER_DAY, o_s, d_s]), ride)
    fare = _fares_at_most(scenario, rules, minute[st], dt, reach_min, o_s, d_s) if profit else 0.0
    fares_at_most = float((arrivals * fare).sum()) if profit else 0.0
    serve = b.columns(driven(st, ride))  # under profit the fare is booked at the request
    b.entries(balance, serve, 1.0)
    b.entries(pickup[st, o_s], serve, -1.0)
    arrive(serve, st + ((tau_o[o_s] + ride) // dt).astype(np.int64), d_s)
    # queue carry: the clients requested before step t and still waiting after it pay a step
    # (the first step a request falls in is free: it may come at the step's end)
    charged = st <= steps - 2 - math.ceil(float(tau_o[np.isfinite(tau_o)].max(initial=0.0)) / dt)
    fresh_pair = arrivals > 0
    carry_cost = np.where(charged & ~fresh_pair, c_e[ci] * dt / 60.0, 0.0)
    carry_upper = np.inf
    if rules.step_patience:
        # no client is carried past the network step holding their simulator step's end
        s_min = float(rules.decision_min)
        last = (np.ceil((st + 1) * dt / s_min) * s_min - 1e-9) // dt
        carry_upper = np.where(last > st, np.inf, 0.0)
    if profit:  # nobody still waits at the end: each client is served or gives up their fare
        carry_upper = np.where(st < steps - 1, carry_upper, 0.0)
    queue = b.columns(carry_cost, carry_upper)
    b.entries(balance, queue, 1.0)
    b.entries(balance[1:][ci[1:] == ci[:-1]], queue[:-1][ci[1:] == ci[:-1]], -1.0)
    k_at = np.flatnonzero(charged & fresh_pair)  # k >= w - A where fresh clients may be carried
    k_col = b.columns(c_e[ci[k_at]] * dt / 60.0)
    k_row = b.rows(-arrivals[k_at], np.inf)
    b.entries(k_row, k_col, 1.0)
    b.entries(k_row, queue[k_at], -1.0)
    u_at = np.flatnonzero(fresh_pair)
    if profit:
        u_cost = fare[u_at]  # a client never served costs their fare
    elif rules.step_patience:
        # each cell's least loss beyond its clients' shortest wait: they wait to their step's end
        loss = vot * np.maximum(np.minimum(patience_of, t_end - time_) - shortest, 0.0) / 60.0
        cell = np.full(steps * n * n, np.inf)
        np.minimum.at(cell, (step_of * n + origin) * n + destination, loss)
        u_cost = cell[(st[u_at] * n + o_s[u_at]) * n + d_s[u_at]]
    else:
        never = np.minimum(patience, t_end - (st[u_at] + 1) * dt) - tau_o[o_s[u_at]]
        u_cost = c_e[ci[u_at]] * np.maximum(never, 0.0) / 60.0
    u_col = b.columns(u_cost, arrivals[u_at])
    b.entries(balance[u_at], u_col, 1.0)

    # the interior point optimum, without the crossover to a vertex (minutes on a week of
    # atlanta21); its objective is within HiGHS's relative tolerance (1e-8) of the LP's
    # optimum, and a margin a hundred times wider keeps the bound below it
    _, objective = b.solve(method="ipm", crossover=False, log_file=log_file)
    objective -= 1e-6 * abs(objective)
    return Bound(
        value=objective + unavoidable - fares_at_most,
        unavoidable_wait=unavoidable,
        step_min=step_min,
        columns=b.n_cols,
        rows=b.n_rows,
        seconds=time.process_time() - started,
        fares_at_most=fares_at_most,
    )


def _fares_at_most(
    scenario: Scenario,
    rules: Rules,
    start: np.ndarray,
    dt: float,
    longest_pickup: float,
    origin: np.ndarray,
    destination: np.ndarray,
) -> np.ndarray:
    """The dearest fare of the hours in which a client requesting in the network step that
    starts at minute of week ``start`` can be picked up: up to the step's end plus their
    patience (the simulator's step under ``patience="step"``) and the longest pick-up."""
    patience = float(rules.decision_min) if rules.step_patience else scenario.max_wait_min
    first = start // 60
    span = np.minimum((start + dt + patience + longest_pickup) // 60 - first, HOURS_PER_DAY - 1)
    fares = scenario.fare_per_trip
    best = np.full(len(start), -np.inf)
    for k in range(int(span.max(initial=0.0)) + 1):
        hour = (first.astype(np.int64) + k) % HOURS_PER_DAY
        best = np.where(k <= span, np.maximum(best, fares[hour, origin, destination]), best)
    return best
