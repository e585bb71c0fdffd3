"""Build a learner and the env it trains on from a `LearnerConfig`."""

from __future__ import annotations

import numpy as np
import torch

from savmarl.envs.core import EnvConfig
from savmarl.envs.parallel import FleetParallelEnv, FleetPlannerParallelEnv
from savmarl.envs.planner import stay_actions
from savmarl.errors import ConfigError
from savmarl.policies.algorithms import algorithm, check_supported
from savmarl.policies.config import LearnerConfig, check_network_size
from savmarl.policies.learning import Learner
from savmarl.policies.settings import LEARNING_ENV
from savmarl.scenario import Scenario
from savmarl.validation import check_memory


def make_env(
    scenario: Scenario, config: LearnerConfig, env: EnvConfig | None = None
) -> FleetParallelEnv | FleetPlannerParallelEnv:
    """The planner env for the centralised learner, the zones-as-agents env otherwise.

    ``env`` None is `LEARNING_ENV`. The learner decides the episode length and reads the mask
    from the info. A decision the algorithm does not learn is a `ConfigError`.
    """
    env = LEARNING_ENV if env is None else env
    env_config = EnvConfig.build(env, mask_mode="info", episode_hours=config.episode_hours)
    check_supported(config.algorithm, decision=env_config.decision)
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
) -> Learner:
    """A fresh learner for ``config.algorithm`` (its class in `ALGORITHMS`) reading states of
    width ``state_dim`` (default 3n, the study's observation;
    `savmarl.envs.planner.observation_size` gives it).

    ``stay`` is each zone's "stay" action index (`savmarl.envs.planner.stay_actions`; default
    0, as in a nearest-zones table), which ``start_from_stay`` favours at the start. A learner
    may also need the env's ``decision`` and the ``scenario`` (PPO's graph network passes
    messages over its zone graph)."""
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device", config.device, "'cpu': no CUDA device is available here")
    entry = check_supported(
        config.algorithm, decision=decision, sharing=config.sharing, network=config.network
    )
    check_learner_size(n_zones, n_actions, config, state_dim)
    return entry.learner_class().build(
        n_zones, n_actions, config, state_dim=state_dim, stay=stay, decision=decision,
        scenario=scenario,
    )  # fmt: skip


def check_learner_size(
    n_zones: int, n_actions: int, config: LearnerConfig, state_dim: int | None = None
) -> None:
    """Refuse, before anything is allocated, a learner whose network or replay buffer for
    this city would exceed the memory budget (a `ConfigError` naming the field)."""
    state_dim = 3 * n_zones if state_dim is None else state_dim
    copies = n_zones if config.sharing == "independent" else 1
    # an upper bound over the learners: a zone's one-hot beside the state, every zone's actions
    check_network_size(config, state_dim + n_zones, n_zones * n_actions, copies)
    if "buffer_size" in algorithm(config.algorithm).section:  # it keeps a replay buffer
        per_step = 8 * state_dim + 8 * n_zones + 4 + n_zones * n_actions
        check_memory(
            "buffer_size", config.buffer_size, float(config.buffer_size) * per_step,
            "replay buffer for this city",
        )  # fmt: skip


def learner_for_env(
    fleet_env: FleetParallelEnv | FleetPlannerParallelEnv, config: LearnerConfig
) -> Learner:
    """A fresh learner sized for ``fleet_env``: its zones, actions, state width, stays and
    decision (and its scenario, for the graph network)."""
    core = fleet_env.core
    learner = make_learner(
        core.n_zones, core.n_actions, config, int(np.prod(fleet_env.state_space.shape)),
        stay_actions(core.table), decision=fleet_env.config.decision, scenario=core.scenario,
    )  # fmt: skip
    # an episode ("week") of the env's steps: exploration schedules span the run's steps
    learner.episode_steps = fleet_env.config.steps_per_episode
    return learner
