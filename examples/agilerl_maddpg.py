"""AgileRL's MADDPG, MATD3 and IPPO on the zones as agents, masked, with AgileRL's own loops.

AgileRL reads action masks from ``info["action_mask"]`` and refuses them in the observation,
so the env needs ``mask_mode="info"``. Its IPPO stacks the zones' masks after ``None in
masks``, which fails on numpy arrays ("The truth value of an array ... is ambiguous"): the
small wrapper below hands it the masks as lists of ints. MADDPG and MATD3 take the numpy
masks as they are. AgileRL sums the agents' rewards into its score (``sum_scores=True``):
every zone gets the same shared reward, so its score is the env's reward times the number of
zones, 21 on atlanta21.

AgileRL pins pettingzoo<1.27: it needs an environment of its own (``make test-agilerl``).

    python examples/agilerl_maddpg.py                     # MADDPG, then IPPO: 336 steps each
    python examples/agilerl_maddpg.py --algorithm matd3   # one of them (repeatable)
    python examples/agilerl_maddpg.py --quick             # a handful of steps (the clients test)
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import torch
from agilerl.algorithms import IPPO, MADDPG, MATD3
from agilerl.components.replay_buffer import ReplayBuffer
from agilerl.training.train_multi_agent_off_policy import train_multi_agent_off_policy
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy
from pettingzoo.utils.wrappers import BaseParallelWrapper

from savmarl import fleet_v0
from savmarl.policies.settings import LEARNING_ENV


class ListMasks(BaseParallelWrapper):
    """The env with each ``info["action_mask"]`` as a list of ints, which AgileRL's IPPO takes
    (it cannot test a list of numpy arrays for ``None``)."""

    @staticmethod
    def _lists(infos: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        for info in infos.values():
            if isinstance(info.get("action_mask"), np.ndarray):
                info["action_mask"] = info["action_mask"].tolist()
        return infos

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, self._lists(infos)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return observations, rewards, terminations, truncations, self._lists(infos)


def make_env(hours: int) -> Any:
    """atlanta21's 21 zones as agents, on the env the learners train on (LEARNING_ENV: the
    extended observation, dollars per vehicle-hour as the reward), masks in the infos."""
    return fleet_v0.parallel_env(
        scenario="atlanta21", config=LEARNING_ENV, mask_mode="info", episode_hours=hours
    )


def spaces_of(env: Any) -> tuple[list, list, list[str]]:
    agents = list(env.possible_agents)
    observations = [env.observation_space(agent) for agent in agents]
    return observations, [env.action_space(agent) for agent in agents], agents


def weights(agent: Any) -> torch.Tensor:
    """Every actor weight of ``agent``, as one vector."""
    actors = agent.actors.values() if hasattr(agent.actors, "values") else agent.actors
    return torch.cat([p.detach().flatten().clone() for a in actors for p in a.parameters()])


def trained(agent: Any, before: torch.Tensor) -> tuple[int, float]:
    """The env steps ``agent`` took and how far its actors' weights moved: a run that never
    updated them has not trained, and stops here."""
    moved = float((weights(agent) - before).norm())
    if moved == 0:
        raise SystemExit(f"{type(agent).__name__}: no update in {agent.steps} steps")
    return int(agent.steps), moved


def train_off_policy(algorithm: type, steps: int, hours: int) -> tuple[int, float]:
    """MADDPG or MATD3, unmodified: AgileRL's loop, the env's numpy masks in the infos."""
    env = make_env(hours)
    env.reset(seed=0)
    observations, actions, agents = spaces_of(env)
    agent = algorithm(
        observations, actions, agent_ids=agents, batch_size=16, learn_step=4,
        net_config={"encoder_config": {"hidden_size": [64]}}, device="cpu",
    )  # fmt: skip
    memory = ReplayBuffer(max_size=10_000, device="cpu")
    before = weights(agent)
    train_multi_agent_off_policy(
        env, "savmarl-atlanta21", algorithm.__name__, [agent], memory, max_steps=steps,
        evo_steps=steps, eval_steps=hours, eval_loop=1, verbose=False,
    )  # fmt: skip
    return trained(agent, before)


def train_ippo(steps: int, hours: int) -> tuple[int, float]:
    env = ListMasks(make_env(hours))
    env.reset(seed=0)
    observations, actions, agents = spaces_of(env)
    agent = IPPO(
        observations, actions, agent_ids=agents, batch_size=hours, learn_step=hours,
        update_epochs=2, net_config={"encoder_config": {"hidden_size": [64]}}, device="cpu",
    )  # fmt: skip
    before = weights(agent)
    train_multi_agent_on_policy(
        env, "savmarl-atlanta21", "IPPO", [agent], max_steps=steps, evo_steps=steps,
        eval_steps=hours, eval_loop=1, verbose=False,
    )  # fmt: skip
    return trained(agent, before)


TRAINERS = {
    "maddpg": lambda steps, hours: train_off_policy(MADDPG, steps, hours),
    "matd3": lambda steps, hours: train_off_policy(MATD3, steps, hours),
    "ippo": train_ippo,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    parser.add_argument("--algorithm", choices=sorted(TRAINERS), action="append")
    options = parser.parse_args()
    torch.set_num_threads(1)  # one thread is faster for these small networks
    torch.manual_seed(0)
    steps, hours = (48, 8) if options.quick else (336, 24)
    done = []
    for name in options.algorithm or ["maddpg", "ippo"]:
        taken, moved = TRAINERS[name](steps, hours)
        done.append(f"{name.upper()} for {taken} steps (actor weights moved {moved:.3g})")
    print(f"trained {' and '.join(done)} on atlanta21's 21 zones, masked")


if __name__ == "__main__":
    main()
