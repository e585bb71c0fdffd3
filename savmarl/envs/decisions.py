"""The three ways an env's action becomes the simulator's hourly routing and rebalancing.

The core takes two plain arrays an hour (`savmarl.sim.Simulator.step`): where the vehicles
freed in each zone drive (a destination per zone, or a routing matrix of probabilities), and
how many parked vehicles move from zone to zone at the hour's start. The envs offer three
decisions on top of it (``EnvConfig.decision``; docs/envs.md):

* ``"destination"``: each zone names one of its A choices. Freed vehicles drive there; parked
  vehicles stay, unless ``move_parked`` (the study's reading) sends them along too.
* ``"distribution"``: each zone gives weights over its A choices; each freed vehicle draws its
  destination from them. Parked vehicles stay.
* ``"rebalance"``: the planner gives each zone's desired share of the idle (parked) fleet; a
  min-cost flow over the allowed moves turns it into whole vehicles at least empty-km cost
  (HiGHS, through its own bindings). Freed vehicles stay where they drop their clients.
"""

from __future__ import annotations

import os
import sys

import numpy as np
from scipy.sparse import coo_array, hstack, identity, vstack

from savmarl.envs.planner import stay_actions
from savmarl.errors import SavmarlError


def to_routing(table: np.ndarray, weights: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The (n, n) routing matrix of per-zone weights over the zones' A choices.

    A zone's weights are normalised to sum to 1 after negative, non-finite and masked entries
    are set to 0. A zone whose weights are all 0 then, or whose row is not A numbers, stays;
    such rows and rows with weight on masked choices count as illegal.
    """
    n, width = table.shape
    zones = np.arange(n)
    raw = np.asarray(weights, dtype=np.float64)
    if raw.shape != (n, width):
        raw = np.full((n, width), np.nan)
    finite = np.where(np.isfinite(raw) & (raw > 0), raw, 0.0)
    allowed = finite * (mask == 1)
    total = allowed.sum(axis=1)
    bad_row = ~np.isfinite(raw).all(axis=1) | (total <= 0) | (allowed != finite).any(axis=1)
    route = np.zeros((n, n))
    for i in range(n):
        if total[i] > 0:
            np.add.at(route[i], table[i], allowed[i] / total[i])
    stays = total <= 0
    route[zones[stays], table[zones[stays], stay_actions(table)[stays]]] = 1.0
    return route, int(bad_row.sum())


def desired_counts(shares: np.ndarray, idle: np.ndarray) -> tuple[np.ndarray, int]:
    """Whole vehicles per zone from desired shares of the idle fleet, by largest remainders.

    Shares are normalised to sum to 1; a negative or non-finite share is illegal and stands
    for the zone's current share (it asks for no change). All shares 0: no change anywhere.
    """
    idle = np.asarray(idle, dtype=np.int64)
    total = int(idle.sum())
    raw = np.asarray(shares, dtype=np.float64).reshape(-1)
    if raw.shape != idle.shape:
        return idle.copy(), len(idle)
    bad = ~np.isfinite(raw) | (raw < 0)
    current = idle / total if total > 0 else np.zeros(len(idle))
    wanted = np.where(bad, current, raw)
    if total == 0 or wanted.sum() <= 0:
        return idle.copy(), int(bad.sum())
    exact = wanted / wanted.sum() * total
    counts = np.floor(exact).astype(np.int64)
    short = total - int(counts.sum())
    order = np.argsort(-(exact - counts), kind="stable")  # the largest remainders first
    counts[order[:short]] += 1
    return counts, int(bad.sum())


def _quiet_highs():
    """A HiGHS instance that prints nothing.

    Its constructor writes a banner to the process's standard output before any option can be
    set (HiGHS issue #1702), so standard output is pointed at the null device around it.
    """
    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            solver = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    solver.setOptionValue("output_flag", False)
    return solver


def allowed_moves(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (source, target) zone pairs a zone may send to: its table row, itself excluded."""
    n = table.shape[0]
    pairs = sorted({(i, int(j)) for i in range(n) for j in table[i] if int(j) != i})
    return (np.array([i for i, _ in pairs], np.int64), np.array([j for _, j in pairs], np.int64))


def incidence(n: int, sources: np.ndarray, targets: np.ndarray) -> tuple[coo_array, coo_array]:
    """(n, m) 0/1 matrices: move e leaves zone ``sources[e]`` and enters ``targets[e]``."""
    m = len(sources)
    columns = np.arange(m)
    leaving = coo_array((np.ones(m), (sources, columns)), shape=(n, m))
    entering = coo_array((np.ones(m), (targets, columns)), shape=(n, m))
    return leaving, entering


def as_moves(n: int, sources: np.ndarray, targets: np.ndarray, flows: np.ndarray) -> np.ndarray:
    """(n, n) int64 whole vehicles from an LP's flows along the moves (float dust rounded)."""
    moves = np.zeros((n, n), np.int64)
    np.add.at(moves, (sources, targets), np.rint(flows).astype(np.int64))
    return moves


class FixedLP:
    """``min c x`` subject to ``row_lower <= A x <= row_upper`` and ``x >= 0``, with ``c`` and
    ``A`` fixed and the row bounds given at each `solve`.

    The model is built once, with HiGHS's own bindings (highspy), and each solve changes only
    the row bounds: `scipy.optimize.linprog` rebuilds and re-checks the model on every call,
    which costs more than the small LPs savmarl solves every hour. Each solve starts from
    scratch: a warm start would make the answer depend on earlier solves among equally good
    optima, and a resumed run would then differ from an uninterrupted one.
    """

    def __init__(self, cost: np.ndarray, matrix) -> None:
        self.cost = np.asarray(cost, dtype=np.float64)
        self.matrix = matrix.tocsc()
        self._solver = None

    def _build(self):
        import highspy

        solver = _quiet_highs()
        rows, columns = self.matrix.shape
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = columns, rows
        lp.col_cost_ = self.cost
        lp.col_lower_ = np.zeros(columns)
        lp.col_upper_ = np.full(columns, highspy.kHighsInf)
        lp.row_lower_ = np.full(rows, -highspy.kHighsInf)
        lp.row_upper_ = np.zeros(rows)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = self.matrix.indptr
        lp.a_matrix_.index_ = self.matrix.indices
        lp.a_matrix_.value_ = self.matrix.data
        solver.passModel(lp)
        self._rows = np.arange(rows, dtype=np.int32)
        self._optimal = highspy.HighsModelStatus.kOptimal
        self.unbounded = highspy.kHighsInf
        return solver

    def solve(self, row_lower: np.ndarray | None, row_upper: np.ndarray) -> np.ndarray:
        """The optimal ``x``; ``row_lower=None`` leaves every row unbounded below."""
        if self._solver is None:
            self._solver = self._build()
        solver = self._solver
        upper = np.asarray(row_upper, dtype=np.float64)
        lower = np.full(len(upper), -self.unbounded) if row_lower is None else row_lower
        solver.changeRowsBounds(len(upper), self._rows, np.asarray(lower, np.float64), upper)
        solver.clearSolver()
        solver.run()
        if solver.getModelStatus() != self._optimal:
            status = solver.modelStatusToString(solver.getModelStatus())
            raise SavmarlError(f"HiGHS found no optimum ({status})")
        return np.asarray(solver.getSolution().col_value)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_solver"] = None  # a solver does not pickle; it is rebuilt on first use
        return state


class RebalanceFlow:
    """The min-cost flow that moves idle vehicles towards desired counts over allowed moves.

    Variables are the moves ``x[i -> j]`` along the action table's edges (j != i) and one
    shortfall per zone. It minimises the moves' empty km plus a shortfall penalty larger than
    any route's km, subject to: zone i ends with at least its desired count, less its
    shortfall; zone i sends at most its idle vehicles. The constraint matrix is a network
    matrix, so the simplex vertex HiGHS returns is integral; counts are rounded only to drop
    float dust. It is a `FixedLP`: built once, re-solved every hour.
    """

    def __init__(self, table: np.ndarray, distance_km: np.ndarray) -> None:
        n = table.shape[0]
        self.n = n
        self.sources, self.targets = allowed_moves(table)
        cost = distance_km[self.sources, self.targets]
        penalty = 10.0 * (float(distance_km.max()) + 1.0)
        leaving, entering = incidence(n, self.sources, self.targets)
        shortfall = identity(n, format="coo")
        # ending count: idle - out + in + shortfall >= desired, i.e. out - in - shortfall <=
        # idle - desired; and out <= idle
        matrix = vstack(
            [hstack([leaving - entering, -shortfall]), hstack([leaving, coo_array((n, n))])]
        )
        self.lp = FixedLP(np.concatenate([cost, np.full(n, penalty)]), matrix)

    def solve(self, idle: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """(n, n) int64 moves: ``moves[i, j]`` idle vehicles from zone i to zone j."""
        if len(self.sources) == 0 or np.array_equal(idle, desired):
            return np.zeros((self.n, self.n), np.int64)
        try:
            x = self.lp.solve(None, np.concatenate([idle - desired, idle]))
        except SavmarlError as error:
            raise SavmarlError(f"rebalancing flow: {error}") from None
        return as_moves(self.n, self.sources, self.targets, x[: len(self.sources)])
