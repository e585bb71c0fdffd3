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

Each decision is one `Decision` object (`DECISION_MODES`, `decision_mode`): its action spaces,
its mask's form, its conversion of an action into the routing and rebalancing, and what a
learner needs to know of its action's form. The envs and the learners ask it; no other code
tells the decisions apart by name.
"""

from __future__ import annotations

import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from gymnasium import spaces
from scipy.sparse import coo_array, hstack, identity, vstack

from savmarl.envs.planner import stay_actions, to_destinations
from savmarl.errors import ConfigError, SavmarlError
from savmarl.validation import is_integer
from savmarl.vocabulary import DECISIONS

if TYPE_CHECKING:
    from savmarl.sim import Simulator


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


def quiet_highs():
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

        solver = quiet_highs()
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


# ---------------------------------------------------------------- the decision objects
class HourPlan(NamedTuple):
    """What a joint action asks of the simulator's hour (`savmarl.sim.Simulator.step`)."""

    routing: np.ndarray
    """(n,) a destination per zone, or an (n, n) routing matrix of probabilities."""
    moves: np.ndarray | None
    """(n, n) int64 parked vehicles moved at the hour's start, or None (none move)."""
    illegal: int
    """Zones whose action was applied as "stay" (or "no change")."""


def _as_index(value: Any, n_actions: int) -> int:
    """An action index, or -1 (applied as "stay") for anything that is not a valid index."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    if is_integer(value) and 0 <= value < n_actions:
        return int(value)
    return -1


def _as_array(value: Any) -> np.ndarray:
    """``value`` as an array; anything numpy cannot read: an empty one (malformed)."""
    try:
        return np.asarray(value)
    except (TypeError, ValueError):
        return np.empty(0)


class Decision(ABC):
    """What a zone's (or the planner's) action is, and how the env carries it out.

    One object per decision name, stateless and shared (`DECISION_MODES`): the env keeps its
    own state (the action table, the mask, the rebalancing flow) and passes it in. Sizes are
    ``n_zones`` (n) and ``n_actions`` (A, the choices per zone of the action table).
    """

    name: str
    """The decision's name, one of `savmarl.vocabulary.DECISIONS`."""
    discrete: bool
    """True for one action index per zone (a ``Discrete`` space that samples with its mask):
    the form the study's learners (DQN, REINFORCE, VDN) pick. False: a Box of numbers."""
    mask_key: str
    """The observation or info key of the (A,) int8 mask of each zone: ``"action_mask"`` for a
    discrete decision, whose spaces sample with it; ``"choice_mask"`` for a Box decision, which
    does not (PettingZoo's and Gymnasium's checkers read ``action_mask`` as a sampling mask)."""
    allows_move_parked: bool = False
    """Whether ``EnvConfig.move_parked`` (parked vehicles follow the zone's choice) applies."""
    simplex_over_zones: bool = False
    """True when the joint action is one simplex over the zones (shares of the idle fleet);
    False when each zone's choices are its own (one index, or weights over its A choices)."""
    has_stay: bool = True
    """Whether a zone's action has a "stay" choice a learner may favour at the start."""

    # --- spaces
    def zone_width(self, n_actions: int) -> int:
        """The length of one zone's action, and of a learner's output per zone (A, or 1)."""
        return n_actions

    @abstractmethod
    def zone_space(self, n_actions: int) -> spaces.Space:
        """One zone agent's action space."""

    @abstractmethod
    def planner_space(self, n_zones: int, n_actions: int) -> spaces.Space:
        """The planner's action space: every zone's, stacked."""

    def zone_mask_space(self, n_actions: int) -> spaces.Box:
        """One zone's mask under `mask_key`: (A,) int8, 1 for an allowed choice."""
        return spaces.Box(0, 1, (n_actions,), np.int8)

    def planner_mask_space(self, n_zones: int, n_actions: int) -> spaces.Tuple:
        """The planner's masks under `mask_key`: one `zone_mask_space` per zone, the tuple
        form ``MultiDiscrete.sample(mask=...)`` takes."""
        return spaces.Tuple([self.zone_mask_space(n_actions)] * n_zones)

    # --- actions as the core takes them
    @abstractmethod
    def no_action(self, n_zones: int, n_actions: int) -> np.ndarray:
        """The joint action that stands for a missing or malformed one (counted as illegal)."""

    @abstractmethod
    def stay_action(self, table: np.ndarray) -> np.ndarray:
        """A legal joint action that moves no vehicle (``table``: the (n, A) action table)."""

    @abstractmethod
    def zone_action(self, value: Any, n_actions: int) -> Any:
        """One zone's action as the joint action holds it; malformed: the missing value."""

    @abstractmethod
    def planner_action(self, action: Any, n_zones: int, n_actions: int) -> np.ndarray:
        """A planner's joint action as the core takes it; malformed: `no_action` (illegal)."""

    def agent_actions(self, agents: Sequence[str], actions: np.ndarray) -> dict[str, Any]:
        """The zone agents' actions of a learner's joint (n, ...) action, row i for agent i."""
        return dict(zip(agents, actions, strict=True))

    # --- carrying the action out
    def parked_move(self, move_parked: bool) -> bool:
        """Whether the hour's decision moves parked vehicles (it then masks by them too)."""
        return move_parked

    def flow(self, table: np.ndarray, distance_km: np.ndarray) -> RebalanceFlow | None:
        """The env's rebalancing flow over the table's moves, for a decision that needs one."""
        return None

    @abstractmethod
    def plan(
        self,
        sim: Simulator,
        table: np.ndarray,
        actions: np.ndarray,
        mask: np.ndarray,
        *,
        move_parked: bool = False,
        flow: RebalanceFlow | None = None,
    ) -> HourPlan:
        """The coming hour's routing and rebalancing under the joint action ``actions``, as
        `no_action` or `planner_action` shape it; ``mask`` is the hour's (n, A) mask."""

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        # a pickled env's decision is the shared object again, not a copy
        return decision_mode, (self.name,)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Destination(Decision):
    """Each zone names one of its A choices; its freed vehicles drive there. Parked vehicles
    stay, unless ``move_parked`` (the study's reading) sends them along."""

    name = "destination"
    discrete = True
    mask_key = "action_mask"
    allows_move_parked = True

    def zone_space(self, n_actions: int) -> spaces.Discrete:
        return spaces.Discrete(n_actions)

    def planner_space(self, n_zones: int, n_actions: int) -> spaces.MultiDiscrete:
        return spaces.MultiDiscrete([n_actions] * n_zones)

    def no_action(self, n_zones: int, n_actions: int) -> np.ndarray:
        return np.full(n_zones, -1, np.int64)

    def stay_action(self, table: np.ndarray) -> np.ndarray:
        return stay_actions(table).astype(np.int64)

    def zone_action(self, value: Any, n_actions: int) -> int:
        return _as_index(value, n_actions)

    def planner_action(self, action: Any, n_zones: int, n_actions: int) -> np.ndarray:
        array = _as_array(action)
        if array.shape != (n_zones,) or not np.issubdtype(array.dtype, np.integer):
            return self.no_action(n_zones, n_actions)
        return np.where((array >= 0) & (array < n_actions), array, -1).astype(np.int64)

    def agent_actions(self, agents: Sequence[str], actions: np.ndarray) -> dict[str, int]:
        return {agent: int(a) for agent, a in zip(agents, actions, strict=True)}

    def plan(
        self,
        sim: Simulator,
        table: np.ndarray,
        actions: np.ndarray,
        mask: np.ndarray,
        *,
        move_parked: bool = False,
        flow: RebalanceFlow | None = None,
    ) -> HourPlan:
        destinations, illegal = to_destinations(table, actions, mask)
        moves = sim.parked_moves(destinations) if move_parked else None
        return HourPlan(destinations, moves, illegal)


class _BoxDecision(Decision):
    """A decision whose action is numbers in [0, 1]: a Box, with its mask as `choice_mask`."""

    discrete = False
    mask_key = "choice_mask"

    @abstractmethod
    def planner_shape(self, n_zones: int, n_actions: int) -> tuple[int, ...]:
        """The shape of the planner's joint action."""

    def zone_space(self, n_actions: int) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (self.zone_width(n_actions),), np.float32)

    def planner_space(self, n_zones: int, n_actions: int) -> spaces.Box:
        return spaces.Box(0.0, 1.0, self.planner_shape(n_zones, n_actions), np.float32)

    def no_action(self, n_zones: int, n_actions: int) -> np.ndarray:
        return np.full(self.planner_shape(n_zones, n_actions), np.nan)

    def zone_action(self, value: Any, n_actions: int) -> Any:
        width = self.zone_width(n_actions)
        try:
            array = np.asarray(value, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            array = np.empty(0)
        if array.shape != (width,):
            array = np.full(width, np.nan)
        return array if width > 1 else array[0]

    def planner_action(self, action: Any, n_zones: int, n_actions: int) -> np.ndarray:
        array = _as_array(action)
        shape = self.planner_shape(n_zones, n_actions)
        number = array.shape == shape and np.issubdtype(array.dtype, np.number)
        return array.astype(np.float64) if number else self.no_action(n_zones, n_actions)


class Distribution(_BoxDecision):
    """Each zone gives weights over its A choices; each freed vehicle draws its destination
    from them (`to_routing`). Parked vehicles stay."""

    name = "distribution"

    def planner_shape(self, n_zones: int, n_actions: int) -> tuple[int, ...]:
        return (n_zones, n_actions)

    def stay_action(self, table: np.ndarray) -> np.ndarray:
        n = table.shape[0]
        weights = np.zeros(table.shape)
        weights[np.arange(n), stay_actions(table)] = 1.0
        return weights

    def plan(
        self,
        sim: Simulator,
        table: np.ndarray,
        actions: np.ndarray,
        mask: np.ndarray,
        *,
        move_parked: bool = False,
        flow: RebalanceFlow | None = None,
    ) -> HourPlan:
        route, illegal = to_routing(table, actions, mask)
        return HourPlan(route, None, illegal)


class Rebalance(_BoxDecision):
    """The planner gives each zone's desired share of the idle fleet (`desired_counts`); the
    min-cost flow (`RebalanceFlow`) moves parked vehicles towards it. Freed vehicles stay."""

    name = "rebalance"
    simplex_over_zones = True
    has_stay = False

    def zone_width(self, n_actions: int) -> int:
        return 1

    def planner_shape(self, n_zones: int, n_actions: int) -> tuple[int, ...]:
        return (n_zones,)

    def stay_action(self, table: np.ndarray) -> np.ndarray:
        return np.zeros(table.shape[0])  # all shares 0: no change anywhere

    def parked_move(self, move_parked: bool) -> bool:
        return True  # the flow moves parked vehicles only

    def flow(self, table: np.ndarray, distance_km: np.ndarray) -> RebalanceFlow:
        return RebalanceFlow(table, distance_km)

    def plan(
        self,
        sim: Simulator,
        table: np.ndarray,
        actions: np.ndarray,
        mask: np.ndarray,
        *,
        move_parked: bool = False,
        flow: RebalanceFlow | None = None,
    ) -> HourPlan:
        if flow is None:
            raise SavmarlError("the rebalance decision needs its flow (Decision.flow)")
        idle = sim.parked_per_zone()
        desired, illegal = desired_counts(actions, idle)
        moves = flow.solve(idle, desired)
        return HourPlan(np.arange(table.shape[0]), moves, illegal)


DECISION_MODES: dict[str, Decision] = {
    mode.name: mode for mode in (Destination(), Distribution(), Rebalance())
}
"""Every decision's object, by name, in the order of `savmarl.vocabulary.DECISIONS`."""
assert tuple(DECISION_MODES) == DECISIONS, "a decision named in the vocabulary has no object"


def decision_mode(name: str) -> Decision:
    """The `Decision` object of a decision name; an unknown name is a `ConfigError`."""
    try:
        return DECISION_MODES[name]
    except (KeyError, TypeError):
        raise ConfigError("decision", name, f"one of {DECISIONS}") from None


def decisions_where(test: str) -> tuple[str, ...]:
    """The decision names whose object has the boolean property ``test`` true, e.g.
    ``decisions_where("discrete")``: what an option valid under some decisions only names."""
    return tuple(name for name, mode in DECISION_MODES.items() if getattr(mode, test))
