"""The PettingZoo parallel env with zones as agents, and its one-agent planner view."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from savmarl.envs.core import EnvConfig, FleetCore
from savmarl.scenario import Scenario


class _FleetEnvBase(ParallelEnv):
    """Seeding, rendering, pickling and episode bookkeeping shared by both parallel views."""

    metadata = {
        "name": "fleet_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        self.config = config
        self.core = FleetCore(scenario, config)
        self.render_mode = config.render_mode
        self.max_cycles = config.steps_per_episode
        self.agents: list[str] = []
        self._np_random: np.random.Generator | None = None

    # --- PettingZoo API
    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    def state(self) -> np.ndarray:
        """The global state (``config.observation``: the study's 3n, the extended 6n + 5 or the
        forecast 19n + 5),
        for centralised critics; bounded by ``state_space``; an error before `reset`."""
        return self.core.global_observation()

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, Any], dict[str, dict]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        if seed is not None:
            self._seed_action_spaces(seed)
        self.core.reset(self._np_random, int(self.max_cycles))
        self.agents = list(self.possible_agents)
        infos = self._infos(self.core.reset_info())
        return self._observations(infos), infos

    def step(self, actions: dict[str, Any]):
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(
                f"step: actions for {sorted(map(str, unknown))}, which are not live agents "
                f"(live: {self.agents[:3]}{'...' if len(self.agents) > 3 else ''})"
            )
        if not self.agents:
            raise RuntimeError("step: the episode is over; call reset()")
        reward, info, done = self.core.step(self._joint_actions(actions))
        agents = self.agents
        rewards = dict.fromkeys(agents, float(reward))
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, bool(done))
        infos = self._infos(info)
        observations = self._observations(infos)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        return self.core.render()

    def _infos(self, info: dict[str, Any]) -> dict[str, dict[str, Any]]:
        """One info per live agent, none sharing a dict or an array with another."""
        agents = self.agents
        # each array copied once for all agents: agent i gets row i of the block
        rows = [
            (key, list(np.repeat(value[None], len(agents), axis=0)))
            for key, value in info.items()
            if isinstance(value, np.ndarray)
        ]
        infos = {}
        for i, agent in enumerate(agents):
            own = dict(info)
            for key, block in rows:
                own[key] = block[i]
            infos[agent] = own
        return infos

    def _seed_action_spaces(self, seed: int) -> None:
        """Seed each agent's action space from the reset seed, apart from the env's streams."""
        # entropy (seed, 1) is not the env's SeedSequence(seed) nor one of its children
        children = np.random.SeedSequence([seed, 1]).spawn(len(self.possible_agents))
        for agent, child in zip(self.possible_agents, children, strict=True):
            self._action_spaces[agent].seed(int(child.generate_state(1)[0]))

    def close(self) -> None:
        self.core.close()

    # --- what the two views define
    def _joint_actions(self, actions: dict[str, Any]) -> np.ndarray:
        raise NotImplementedError

    def _observations(self, infos: dict[str, dict]) -> dict[str, Any]:
        raise NotImplementedError


class FleetParallelEnv(_FleetEnvBase):
    """Zones as agents: each zone's free vehicles choose where to go each step.

    ## Description
    A city cut into zones runs a fleet of shared autonomous vehicles for a week. Every step
    (``step_minutes``, an hour by default) each zone (agent ``zone_i``) picks the destination
    of its vehicles that are free: those parked there at the start of the step and those that
    drop a client there during it. Clients wait,
    vehicles drive empty to pick-ups, relocations and parking, and parked vehicles pay the
    zone's fee (see docs/simulator.md). All agents share one global reward.

    ## Observation Space
    For each agent, the global state followed by the agent's one-hot zone identity (n more
    entries): with ``observation="study"``, ``Box(0, 1, (4n,), float32)`` (each zone's share of
    the coming step's expected demand, its share of the fleet, its free-parking share); with
    ``observation="extended"``, a (7n + 5,) Box of per-zone counts, queues, expected requests
    and the clock; with ``observation="forecast"``, a (20n + 5,) Box that adds six steps of
    free vehicles and expected requests ahead and the relative fare (docs/envs.md). With
    ``mask_mode="dict"`` the observation is
    ``Dict(observation=..., action_mask=Box(0, 1, (A,), int8))``; with ``mask_mode="info"`` the
    mask is ``info["action_mask"]``.

    ## Action Space
    By ``decision`` (docs/envs.md): ``"destination"``: ``Discrete(A)``, the index of the
    destination of the zone's freed vehicles; ``"distribution"``: ``Box(0, 1, (A,))``, weights
    over the zone's choices from which each freed vehicle draws; ``"rebalance"``:
    ``Box(0, 1, (1,))``, the zone's desired share of the idle fleet. ``actions="all"``: A = n
    and choice j is zone j. ``actions="nearest"``: A = k and choice j is the zone's j-th
    nearest zone by travel time, the zone itself first. A zone with no vehicle the step's
    decision could move may only stay. An illegal or missing action is applied as "stay" (no
    change, for a share) and counted in ``info["illegal_actions"]``; an action keyed by a
    non-agent raises ``ValueError``.

    ## Rewards
    The same for every agent, the step's: ``reward="paper"`` gives the study's reward,
    ``-(mean waiting cost + mean empty-driving cost + mean parking fee)``;
    ``reward="total_cost"`` gives minus the step's total cost in dollars; ``reward="profit"``
    the step's fares minus its costs (a scenario with fares only).

    ## Starting State
    Every vehicle parked in its scenario's initial zone, no clients, ``start_hour`` hours
    after the scenario's own start hour.

    ## Episode End
    Truncation after ``episode_steps`` steps, by default ``episode_hours`` of them (168
    hourly steps: one week); never termination.

    ## Arguments
    ``scenario``, ``actions``, ``k``, ``reward``, ``observation``, ``mask_mode``,
    ``step_minutes``, ``episode_hours``, ``episode_steps``, ``start_hour``, ``matching``,
    ``patience``, ``render_mode`` (see `savmarl.envs.core.EnvConfig`), and through
    `savmarl.fleet_v0.parallel_env` a ``protocol`` preset (`savmarl.envs.protocols`).

    ## Info
    Flat and numeric, with the same keys at reset and at every step (`FleetCore.info`):
    ``hour_of_week``, ``minute_of_hour``, ``elapsed_hours``, ``elapsed_steps``,
    ``illegal_actions`` (actions applied as "stay" this step), the (n,) per-zone counts
    ``zone_parked`` ... ``zone_free_parking`` and the step's metrics ``metric_<name>``
    (`HourMetrics.as_dict()`: waits, km, costs, counts; 0 at reset). Each agent gets its own
    dict and arrays.

    ## Version History
    * v0: initial release.
    """

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        super().__init__(scenario, config)
        n, width = self.core.n_zones, self.core.n_actions
        self.possible_agents = [f"zone_{i}" for i in range(n)]
        self.agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.state_space = self.core.state_space()
        self._width = self.state_space.shape[0]
        observation = spaces.Box(
            np.concatenate([self.state_space.low, np.zeros(n, np.float32)]),
            np.concatenate([self.state_space.high, np.ones(n, np.float32)]),
            dtype=np.float32,
        )
        if config.mask_mode == "dict":
            observation = spaces.Dict(
                {
                    "observation": observation,
                    self.core.mask_key: self.core.decision.zone_mask_space(width),
                }
            )
        self._observation_spaces = dict.fromkeys(self.possible_agents, observation)
        # one space object per agent, so that each is seeded on its own
        self._action_spaces = {a: self.core.zone_action_space() for a in self.possible_agents}
        self._identity = np.eye(n, dtype=np.float32)

    def _joint_actions(self, actions: dict[str, Any]) -> np.ndarray:
        joint = self.core.no_action()
        for agent, value in actions.items():
            joint[self.agent_index[agent]] = self.core.zone_action(value)
        return joint

    def _observations(self, infos: dict[str, dict]) -> dict[str, Any]:
        n = self.core.n_zones
        width = self._width
        rows = np.empty((n, width + n), np.float32)
        rows[:, :width] = self.core.global_observation()
        rows[:, width:] = self._identity
        mask = self.core.mask()
        observations = {}
        for agent in self.agents:
            i = self.agent_index[agent]
            if self.config.mask_mode == "dict":
                observations[agent] = {"observation": rows[i], self.core.mask_key: mask[i].copy()}
            else:
                observations[agent] = rows[i]
                infos[agent][self.core.mask_key] = mask[i].copy()
        return observations


class FleetPlannerParallelEnv(_FleetEnvBase):
    """The study's single planner: one agent decides every zone's destination each step.

    Same dynamics, reward and info as `FleetParallelEnv`, from the same core.

    * ``possible_agents == ["planner"]``.
    * Observation: the global state, ``state_space`` (the study's ``Box(0, 1, (3n,), float32)``
      or the extended (6n + 5,) or forecast (19n + 5,) Box, by ``observation``). With
      ``mask_mode="dict"``,
      ``Dict(observation=..., action_mask=Tuple(n x Box(0, 1, (A,), int8)))``, the per-zone
      masks in the tuple form that ``MultiDiscrete.sample(mask=...)`` takes; with
      ``mask_mode="info"``, ``info["action_mask"]`` is the same tuple and
      ``info["action_mask_array"]`` the same masks as one (n, A) int8 array.
    * Action: every zone's, stacked: ``MultiDiscrete([A] * n)`` for ``"destination"``,
      ``Box(0, 1, (n, A))`` for ``"distribution"``, ``Box(0, 1, (n,))`` for ``"rebalance"``.
    """

    def __init__(self, scenario: Scenario, config: EnvConfig) -> None:
        super().__init__(scenario, config)
        n, width = self.core.n_zones, self.core.n_actions
        self.possible_agents = ["planner"]
        self.state_space = self.core.state_space()
        observation = self.core.state_space()
        if config.mask_mode == "dict":
            masks = self.core.decision.planner_mask_space(n, width)
            observation = spaces.Dict({"observation": observation, self.core.mask_key: masks})
        self._observation_spaces = {"planner": observation}
        self._action_spaces = {"planner": self.core.planner_action_space()}

    def _joint_actions(self, actions: dict[str, Any]) -> np.ndarray:
        return self.core.planner_actions(actions.get("planner"))

    def _observations(self, infos: dict[str, dict]) -> dict[str, Any]:
        if not self.agents:
            return {}
        observation = self.core.global_observation()
        mask = self.core.mask()
        if self.config.mask_mode == "dict":
            key = self.core.mask_key
            return {"planner": {"observation": observation, key: tuple(mask.copy())}}
        key = self.core.mask_key
        infos["planner"][key] = tuple(mask.copy())
        infos["planner"][key + "_array"] = mask.copy()
        return {"planner": observation}
