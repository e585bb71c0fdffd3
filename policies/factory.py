"""Build a learner and the env it trains on from a `LearnerConfig`."""

from __future__ import annotations

import numpy as np
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.envs.planner import stay_actions
from savmarl.errors import ConfigError
from savmarl.policies.config import LearnerConfig
from savmarl.policies.learners import DQNLearner, ReinforceLearner
from savmarl.policies.settings import LEARNING_ENV
from savmarl.scenario import Scenario


def make_env(
    scenario: Scenario, config: LearnerConfig, env: EnvConfig | None = None
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The planner env for the centralised learner, the zones-as-agents env otherwise.

    ``env`` None is `LEARNING_ENV`. The learner decides the episode length and reads the mask
    from the info.
    """
    env = LEARNING_ENV if env is None else env
    env_config = EnvConfig.build(env, mask_mode="info", episode_hours=config.episode_hours)
    if env_config.decision != "destination" and config.algorithm != "ppo":
        raise ConfigError(
            "decision", env_config.decision, "'destination': the learners pick one choice a zone "
            "(PPO also learns 'distribution' and 'rebalance')",
        )  # fmt: skip
    view = FleetPlannerParallelEnv if config.sharing == "centralised" else FleetParallelEnv
    return view(scenario, env_config)


def make_learner(
    n_zones: int,
    n_actions: int,
    config: LearnerConfig,
    state_dim: int | None = None,
    stay: np.ndarray | None = None,
    *,
    decision: str = "destination",
    scenario: Scenario | None = None,
):
    """A fresh learner for ``config.algorithm`` reading states of width ``state_dim``
    (default 3n, the study's observation; `savmarl.envs.planner.observation_size` gives it).

    ``stay`` is each zone's "stay" action index (`savmarl.envs.planner.stay_actions`; default
    0, as in a nearest-zones table), which ``start_from_stay`` favours at the start. PPO also
    needs the env's ``decision`` and, for its graph network, the ``scenario`` whose zone graph
    it passes messages over."""
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device", config.device, "'cpu': no CUDA device is available here")
    if config.algorithm in ("ppo", "vdn"):
        return _make_beyond_the_study(
            n_zones, n_actions, config, state_dim, stay, decision, scenario
        )
    learner_class = ReinforceLearner if config.algorithm == "reinforce" else DQNLearner
    return learner_class(n_zones, n_actions, config, state_dim, stay)


def _make_beyond_the_study(n_zones, n_actions, config, state_dim, stay, decision, scenario):
    """PPO (`savmarl.policies.ppo`) and VDN (`savmarl.policies.vdn`)."""
    if config.algorithm == "vdn":
        from savmarl.policies.vdn import VDNLearner

        return VDNLearner(n_zones, n_actions, config, state_dim, stay)
    from savmarl.policies.ppo import PPOLearner

    if state_dim is None:
        raise ConfigError("state_dim", None, "the length of the env's state, for PPO")
    adjacency = None
    if config.network == "graph":
        from savmarl.policies.graph import zone_adjacency

        if scenario is None:
            raise ConfigError("scenario", None, "the scenario whose zone graph PPO runs on")
        adjacency = zone_adjacency(scenario, config.graph_neighbours)
    return PPOLearner(
        n_zones, n_actions, config, state_dim=state_dim, decision=decision, adjacency=adjacency,
        stay=stay,
    )  # fmt: skip


def learner_for_env(fleet_env: FleetParallelEnv | FleetPlannerParallelEnv, config: LearnerConfig):
    """A fresh learner sized for ``fleet_env``: its zones, actions, state width, stays and
    decision (and its scenario, for the graph network)."""
    core = fleet_env.core
    return make_learner(
        core.n_zones, core.n_actions, config, int(np.prod(fleet_env.state_space.shape)),
        stay_actions(core.table), decision=fleet_env.config.decision, scenario=core.scenario,
    )  # fmt: skip
