"""What every savmarl env shares: configuration, the simulator, actions, masks, rewards, clock.

The envs in this package are thin adapters over `FleetCore`; they only change the shapes in
which the same observations, masks and rewards are handed out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from savmarl.envs.decisions import Decision, HourPlan, decision_mode, decisions_where
from savmarl.envs.planner import (
    action_mask,
    action_table,
    global_observation,
    observation_bounds,
)
from savmarl.errors import ConfigError
from savmarl.scenario import HOURS_PER_WEEK, Scenario, get_builtin
from savmarl.sim import HourMetrics, Requests, Simulator, sample_hours
from savmarl.sim.demand import split_into_steps
from savmarl.validation import check_choice, check_flag, check_integer, is_integer
from savmarl.vocabulary import (
    ACTION_KINDS,
    DECISIONS,
    MASK_MODES,
    MATCHINGS,
    OBSERVATIONS,
    PATIENCES,
    RENDER_MODES,
    REWARDS,
)

METRIC_PREFIX = "metric_"
"""``info[METRIC_PREFIX + name]`` is the last simulated step's `HourMetrics` entry ``name``."""
METRIC_NAMES: tuple[str, ...] = (
    *(f.name for f in dataclasses.fields(HourMetrics)),
    "paper_reward",
    "total_cost",
)
"""The entries of `HourMetrics.as_dict`, each under ``METRIC_PREFIX + name`` in every info."""
ZONE_PREFIX = "zone_"
"""``info[ZONE_PREFIX + name]`` is an (n,) int64 array of per-zone counts (`ZONE_COUNTS`)."""
ZONE_COUNTS = ("parked", "movable", "queued", "waiting", "vehicles", "free_parking")
"""The per-zone counts an operator knows when it decides, each under ``ZONE_PREFIX + name``."""
_METRIC_ZEROS = {
    METRIC_PREFIX + f.name: (0 if f.type in (int, "int") else 0.0)
    for f in dataclasses.fields(HourMetrics)
} | {METRIC_PREFIX + "paper_reward": 0.0, METRIC_PREFIX + "total_cost": 0.0}
"""The metric entries before any hour is simulated, with the types a step gives them."""


def metric_entries(metrics: HourMetrics | None) -> dict[str, int | float]:
    """The flat ``metric_*`` info entries of an hour's metrics (all 0 before the first hour).

    Every value is a Python ``int`` or ``float`` of the field's own type, at reset as at every
    step, so clients that build tensor specs from the reset info see fixed dtypes.
    """
    if metrics is None:
        return dict(_METRIC_ZEROS)
    values = metrics.as_dict()
    start = len(METRIC_PREFIX)
    return {key: type(zero)(values[key[start:]]) for key, zero in _METRIC_ZEROS.items()}


def metrics_from_info(info: Mapping[str, Any]) -> HourMetrics:
    """The `HourMetrics` of the hour an info reports, rebuilt from its ``metric_*`` entries."""
    return HourMetrics.from_dict({name: info[METRIC_PREFIX + name] for name in METRIC_NAMES})


def resolve_scenario(scenario: str | Scenario) -> Scenario:
    """A `Scenario` as given, or the built-in one of that name."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return get_builtin(scenario)
    raise ConfigError("scenario", scenario, "a built-in scenario name or a Scenario")


NOT_LEARNT = {"learnt": False}
"""The metadata of an `EnvConfig` field that does not change what a learner learns: where the
mask is handed out, rendering, and the episode length (a learner's own, `LearnerConfig`). Every
other field, those added later included, is one a checkpoint records and a resume compares
(`EnvConfig.learnt`)."""


STEP_MINUTES = tuple(m for m in range(1, 61) if 60 % m == 0)
"""The step lengths an env takes, in minutes: the whole numbers that divide 60."""
PROFIT_REWARD = "profit"
"""The reward that weighs fares: only a scenario with fares gives it."""
LISTED_WHERE_SET = ("step_minutes", "episode_steps", "matching", "patience")
"""Options that `EnvConfig.as_dict` lists only where they differ from their defaults: those
added after the first release, so that what a default config hashes to never changes."""


@dataclass(frozen=True)
class EnvConfig:
    """The options of every savmarl env, validated on construction.

    This is the one place an env option is defined: the factories (`savmarl.fleet_v0`, the
    Gymnasium env), `run_policy`, training and the experiments' `RunSpec` all take an
    ``EnvConfig``, or its fields as keyword arguments. ``docs/envs.md`` documents each field.
    """

    actions: str = "nearest"
    """``"nearest"`` (the zone's k nearest zones, itself first) or ``"all"`` (any zone)."""
    k: int = 4
    """Choices per zone for ``actions="nearest"``."""
    decision: str = "destination"
    """What a zone's action is (`savmarl.envs.decisions`): ``"destination"`` (one of its A
    choices for its freed vehicles), ``"distribution"`` (weights over its A choices, drawn from
    by each freed vehicle) or ``"rebalance"`` (a desired share of the idle fleet, moved there
    by a min-cost flow)."""
    move_parked: bool = False
    """With ``decision="destination"``: parked vehicles also leave for their zone's choice at
    the hour's start, as the study's text reads. Off, parked vehicles stay."""
    reward: str = "paper"
    """``"paper"`` (the study's reward), ``"total_cost"`` (minus the step's dollars),
    ``"cost_per_vehicle"`` (minus the step's dollars per vehicle of the fleet) or ``"profit"``
    (the step's fares minus its costs; only on a scenario with fares)."""
    observation: str = "study"
    """``"study"`` (the study's 3n state, which the baselines read), ``"extended"`` (counts,
    queues, expected requests and the clock; what the learners see by default) or
    ``"forecast"`` (the extended one with six steps of free vehicles and expected requests
    ahead, and each zone's relative fare)."""
    mask_mode: str = field(default="dict", metadata=NOT_LEARNT)
    """``"dict"``: Dict observations with an ``action_mask``; ``"info"``: mask in the info."""
    episode_hours: int = field(default=HOURS_PER_WEEK, metadata=NOT_LEARNT)
    """Hours per episode, ended by truncation: ``episode_hours * 60 / step_minutes`` steps.
    Left at its default where ``episode_steps`` sets the length."""
    start_hour: int = 0
    """Hours after the scenario's own start hour (`Scenario.start_hour`) at which the first
    step lies. 0: the scenario's start (Monday 00:00 for a city whose data covers the whole
    week, so that there it is the hour of week; 19:00 for a city whose data starts then)."""
    render_mode: str | None = field(default=None, metadata=NOT_LEARNT)
    """``None``, ``"rgb_array"`` or ``"human"``."""
    step_minutes: int = 60
    """Minutes simulated by one step, a whole number that divides 60 (`STEP_MINUTES`). Each
    step is one decision; rewards, metrics, observations and masks are the step's. The demand
    stays the scenario's hour-of-week rates: the clients of a seed are the same whatever the
    step."""
    episode_steps: int | None = field(default=None, metadata=NOT_LEARNT)
    """Steps per episode, ended by truncation; None: ``episode_hours`` of steps."""
    matching: str = "radius"
    """How clients meet vehicles (`savmarl.vocabulary.MATCHINGS`): ``"radius"``, the nearest
    free vehicle within the scenario's ``max_pickup_min``; ``"zone"``, only a vehicle of the
    client's own zone."""
    patience: str = "scenario"
    """When an unserved client gives up (`savmarl.vocabulary.PATIENCES`): ``"scenario"``, after the
    scenario's ``max_wait_min``; ``"step"``, at the end of the step they asked in."""

    def __post_init__(self) -> None:
        check_choice("actions", self.actions, ACTION_KINDS)
        check_integer("k", self.k, 1)
        check_choice("decision", self.decision, DECISIONS)
        check_flag("move_parked", self.move_parked)
        if self.move_parked and not decision_mode(self.decision).allows_move_parked:
            names = decisions_where("allows_move_parked")
            allowed = " or ".join(f"decision={name!r}" for name in names)
            raise ConfigError("move_parked", True, f"False unless {allowed}")
        check_choice("reward", self.reward, REWARDS)
        check_choice("observation", self.observation, OBSERVATIONS)
        check_choice("mask_mode", self.mask_mode, MASK_MODES)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ConfigError("render_mode", self.render_mode, f"None or one of {RENDER_MODES}")
        check_integer("episode_hours", self.episode_hours, 1)
        check_integer("start_hour", self.start_hour, 0, HOURS_PER_WEEK - 1)
        if not (is_integer(self.step_minutes) and self.step_minutes in STEP_MINUTES):
            raise ConfigError(
                "step_minutes", self.step_minutes,
                f"a whole number of minutes that divides 60, one of {STEP_MINUTES}",
            )  # fmt: skip
        check_choice("matching", self.matching, MATCHINGS)
        check_choice("patience", self.patience, PATIENCES)
        if self.episode_steps is not None:
            check_integer("episode_steps", self.episode_steps, 1)
            hours = self.episode_steps * self.step_minutes / 60
            # one option sets the length: episode_hours stays at its default or agrees
            if self.episode_hours not in (HOURS_PER_WEEK, hours):
                raise ConfigError(
                    "episode_hours", self.episode_hours,
                    f"its default ({HOURS_PER_WEEK}) when episode_steps={self.episode_steps} "
                    f"sets the length, or {hours:g} (the same length)",
                )  # fmt: skip

    @classmethod
    def build(cls, config: EnvConfig | None = None, **options: Any) -> EnvConfig:
        """``config`` (default: all defaults) with ``options`` set; unknown options are errors."""
        unknown = sorted(set(options) - set(cls.fields()))
        if unknown:
            name = unknown[0]
            raise ConfigError(name, options[name], f"an env option, one of {cls.fields()}")
        return dataclasses.replace(config or cls(), **options)

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The option names."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some options changed, validated again."""
        return self.build(self, **changes)

    @property
    def steps_per_hour(self) -> int:
        """Steps in one hour: 60 / ``step_minutes``."""
        return 60 // self.step_minutes

    @property
    def steps_per_episode(self) -> int:
        """The episode's length in steps: ``episode_steps``, or ``episode_hours`` of steps."""
        if self.episode_steps is not None:
            return self.episode_steps
        return self.episode_hours * self.steps_per_hour

    def first_hour(self, scenario: Scenario) -> int:
        """The hour of week of the episode's first step on ``scenario``: ``start_hour`` hours
        after the scenario's own start hour."""
        return (scenario.start_hour + self.start_hour) % HOURS_PER_WEEK

    def as_dict(self) -> dict[str, Any]:
        """The options as a JSON-ready dict.

        The options of `LISTED_WHERE_SET` appear only where they differ from their defaults,
        so that a config of the options savmarl had before them gives the dict it gave then,
        and the run ids, spec files and checkpoints made from it stay what they were.
        `build` reads such a dict back: a missing option takes its default.
        """
        values = dataclasses.asdict(self)
        for name in LISTED_WHERE_SET:
            if values[name] == _DEFAULTS[name]:
                del values[name]
        return values

    def learnt(self) -> dict[str, Any]:
        """The options that change what a learner learns: every field but the `NOT_LEARNT`,
        each always there (a checkpoint records them all, and a resume compares them)."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.metadata.get("learnt", True)
        }

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Every option's default, those `as_dict` leaves out included: what a record
        written before an option existed had."""
        return dict(_DEFAULTS)

    def changed(self) -> dict[str, Any]:
        """The options that differ from their defaults."""
        return {k: v for k, v in self.as_dict().items() if _DEFAULTS[k] != v}


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
"""Every option's default (every field's default is a plain value)."""


def check_reward_scenario(reward: str, scenario: Scenario) -> None:
    """Refuse a reward the scenario cannot give: ``"profit"`` needs fares."""
    if reward == PROFIT_REWARD and scenario.fare_per_trip is None:
        raise ConfigError(
            "reward", reward, f"a reward without fares: scenario {scenario.name!r} has no "
            "fares (fare_per_trip), so it has no profit",
        )  # fmt: skip


class FleetCore:
    """One simulation seen as a decision problem, one decision per step of
    ``config.step_minutes`` (the study's hourly problem at 60)."""

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        if not isinstance(config, EnvConfig):
            raise ConfigError("config", config, "an EnvConfig")
        check_reward_scenario(config.reward, scenario)
        self.config = config
        self.scenario = scenario
        self.table = action_table(scenario, config.actions, config.k)
        self.sim = Simulator(
            scenario,
            start_hour=config.first_hour(scenario),
            step_minutes=config.step_minutes,
            matching=config.matching,
            patience=config.patience,
        )
        self.episode_steps = config.steps_per_episode
        """Steps of the current episode (`reset` sets it)."""
        self.last_metrics: HourMetrics | None = None
        self.last_plan: HourPlan | None = None
        """The last step's routing and moves (what `savmarl render` draws); None at reset."""
        self._mask: np.ndarray | None = None
        self._renderer = None
        self.decision: Decision = decision_mode(config.decision)
        """The decision's object (`savmarl.envs.decisions`): spaces, mask form, conversion."""
        # parked vehicles move only under the study's reading or through rebalancing
        self._parked_move = self.decision.parked_move(config.move_parked)
        self._flow = self.decision.flow(self.table, scenario.distance_km)

    @property
    def mask_key(self) -> str:
        """Where the mask is handed out (`Decision.mask_key`): ``"action_mask"`` for a discrete
        decision, whose spaces sample with it; ``"choice_mask"`` for a Box one, which does not."""
        return self.decision.mask_key

    @property
    def n_zones(self) -> int:
        """Number of zones."""
        return self.scenario.n_zones

    @property
    def n_actions(self) -> int:
        """Choices per zone."""
        return self.table.shape[1]

    def zone_action_space(self) -> spaces.Space:
        """One zone's action: an index, weights over its choices, or a desired share."""
        return self.decision.zone_space(self.n_actions)

    def planner_action_space(self) -> spaces.Space:
        """The one planner's action: every zone's, stacked."""
        return self.decision.planner_space(self.n_zones, self.n_actions)

    def no_action(self) -> np.ndarray:
        """The joint action that stands for a missing or malformed one (counted as illegal)."""
        return self.decision.no_action(self.n_zones, self.n_actions)

    def zone_action(self, value: Any) -> Any:
        """One zone's action as the joint action holds it; malformed: the missing value."""
        return self.decision.zone_action(value, self.n_actions)

    def reset(self, rng: np.random.Generator, episode_steps: int) -> None:
        """Start an episode of ``episode_steps`` steps drawing from ``rng`` (the env's
        ``np_random``)."""
        self.sim.reset(rng=rng)
        self.episode_steps = episode_steps
        self.last_metrics = None
        self.last_plan = None
        self._mask = action_mask(self.sim, self.table, self._parked_move)

    def require_reset(self, what: str) -> None:
        """Raise a clear error if ``what`` is asked of an env that was never reset."""
        if self._mask is None:
            raise RuntimeError(f"{what} before reset(): call reset() first")

    def global_observation(self) -> np.ndarray:
        """The global state of kind ``config.observation`` (`savmarl.envs.planner`): the
        study's (3n,) shares, or the extended (6n + 5,) counts and clock."""
        self.require_reset("state()")
        return global_observation(self.sim, self.config.observation)

    def state_space(self) -> spaces.Box:
        """The exact bounds of `global_observation`."""
        low, high = observation_bounds(
            self.scenario, self.config.observation, self.config.step_minutes
        )
        return spaces.Box(low, high, dtype=np.float32)

    def hour_reward(self, metrics: HourMetrics) -> float:
        """The reward of ``config.reward`` for a step's metrics (every reward is defined in
        `savmarl.sim.metrics.hour_reward`)."""
        return metrics.reward(self.config.reward, self.scenario.fleet_size)

    def mask(self) -> np.ndarray:
        """(n, A) int8 action mask of the coming step."""
        self.require_reset("the action mask")
        return self._mask

    def flat_mask(self) -> np.ndarray:
        """(n * A,) bool: the mask flattened zone by zone, the form sb3-contrib's
        ``MaskablePPO`` takes for a ``MultiDiscrete`` action."""
        return self.mask().astype(bool).reshape(-1)

    def step(self, actions: np.ndarray) -> tuple[float, dict[str, Any], bool]:
        """Simulate one step under the zones' joint action (see `savmarl.envs.decisions`).

        ``"destination"``: (n,) action indices (-1 or any invalid value: stay);
        ``"distribution"``: (n, A) weights; ``"rebalance"``: (n,) desired shares.
        Returns the reward, the info shared by every agent and whether the episode is over.
        """
        self.require_reset("step()")
        sim = self.sim
        plan = self.decision.plan(
            sim,
            self.table,
            actions,
            self._mask,
            move_parked=self.config.move_parked,
            flow=self._flow,
        )
        metrics = sim.step(plan.routing, rebalance=plan.moves)
        self.last_metrics = metrics
        self.last_plan = plan
        self._mask = action_mask(sim, self.table, self._parked_move)
        info = self.info(plan.illegal)
        return self.hour_reward(metrics), info, sim.step_index >= self.episode_steps

    def info(self, illegal_actions: int = 0) -> dict[str, Any]:
        """The flat, numeric info of the coming decision: the same keys at reset and every step.

        * ``hour_of_week``: the hour the coming decision's step lies in (0 = Monday 00:00);
        * ``minute_of_hour``: the minute of that hour at which the step starts (always 0 at
          hourly steps);
        * ``elapsed_hours``: whole hours simulated in the episode (0 at reset);
        * ``elapsed_steps``: steps simulated in the episode (0 at reset);
        * ``illegal_actions``: actions of the last step applied as "stay" (0 at reset);
        * ``zone_parked``, ``zone_movable`` (what the coming decision could move: vehicles due
          to drop off, and parked ones where the decision moves them), ``zone_queued`` (clients
          waiting unassigned, by origin), ``zone_waiting`` (clients by origin),
          ``zone_vehicles`` (busy or not), ``zone_free_parking``: (n,) int64 arrays;
        * ``metric_<name>`` for every entry of the last step's `HourMetrics.as_dict`
          (`METRIC_NAMES`), all 0 at reset.

        Every call returns new arrays; the envs copy them again for each agent.
        """
        self.require_reset("info()")
        sim = self.sim
        counts = {
            "parked": sim.parked_per_zone(),
            "movable": sim.movable_vehicles(parked=self._parked_move),
            "queued": sim.queued_per_zone(),
            "waiting": sim.waiting_per_zone(),
            "vehicles": sim.vehicles_per_zone(),
            "free_parking": sim.free_parking(),
        }
        return {
            "hour_of_week": int(sim.hour_of_week),
            "minute_of_hour": int(sim.time_min % 60),
            "elapsed_hours": int(sim.time_min // 60),
            "elapsed_steps": int(sim.step_index),
            "illegal_actions": int(illegal_actions),
            **{ZONE_PREFIX + name: np.array(counts[name], np.int64) for name in ZONE_COUNTS},
            **metric_entries(self.last_metrics),
        }

    def reset_info(self) -> dict[str, Any]:
        """The info at reset: `info` with no illegal action and every metric 0."""
        return self.info()

    def what_if(
        self, plans: list[np.ndarray], steps: int, rng: np.random.Generator | None = None
    ) -> list[float]:
        """The total cost of the coming ``steps`` steps under each plan of step-start moves.

        Each plan is an (n, n) rebalancing for the coming step; after it no vehicle is moved
        and freed vehicles stay. Every plan meets the same clients: the episode's actual ones
        (``rng=None``: perfect information), or clients drawn from the scenario's rates with
        ``rng``, a caller's own generator (what a model of the demand predicts).
        """
        sim = self.sim
        clients = sim.upcoming_requests(steps) if rng is None else self.drawn_requests(rng, steps)
        stay = np.arange(self.n_zones)
        costs = []
        for plan in plans:
            twin = sim.fork()
            total = twin.step(stay, clients[0], rebalance=plan).total_cost
            total += sum(twin.step(stay, step).total_cost for step in clients[1:])
            costs.append(float(total))
        return costs

    def drawn_requests(self, rng: np.random.Generator, steps: int) -> list[Requests]:
        """Clients of the coming ``steps`` steps drawn from the scenario's rates with ``rng``,
        one `Requests` a step: the hours the steps lie in are drawn whole, then cut into steps,
        as the simulator draws its own (at hourly steps: the coming hours)."""
        sim = self.sim
        step = sim.step_minutes
        into_hour = int(sim.time_min % 60)
        hours = -(-(into_hour + steps * step) // 60)  # the hours the steps reach into
        of_week = (sim.hour_of_week + np.arange(hours)) % HOURS_PER_WEEK
        rates = self.scenario.demand_per_hour[of_week]
        hour_start = sim.time_min - into_hour
        drawn = sample_hours(rng, rates, hour_start, self.scenario.value_of_time)
        first = into_hour // step  # the coming step's index within its hour
        return split_into_steps(drawn, hour_start, step)[first : first + steps]

    def planner_actions(self, action: Any) -> np.ndarray:
        """A planner's joint action as the core takes it; malformed: `no_action` (illegal)."""
        return self.decision.planner_action(action, self.n_zones, self.n_actions)

    def render(self) -> np.ndarray | None:
        """Draw the current state in the configured render mode (None: no rendering)."""
        if self.config.render_mode is None:
            return None
        if self._renderer is None:
            from savmarl.envs.render import Renderer  # matplotlib only when rendering

            self._renderer = Renderer(self.scenario, self.config.render_mode)
        return self._renderer.draw(self.sim, self.last_metrics)

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # a figure does not pickle; it is rebuilt on demand
        return state
