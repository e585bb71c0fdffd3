"""RLlib PPO on the zones as agents: one policy shared by every zone, with action masks.

RLlib's action-masking module (``ActionMaskingTorchRLModule``) reads Dict observations
``{"observations", "action_mask"}``; savmarl's shipped `RLlibMaskLayout` renames savmarl's
``"observation"`` key to that layout, and ``ParallelPettingZooEnv`` does the rest. RLlib pins
gymnasium==1.2.2, so it needs an environment of its own (examples/requirements-rllib.txt).

    python examples/rllib_ppo.py            # a few seconds of training
    python examples/rllib_ppo.py --quick    # a handful of steps (the clients test)
"""

from __future__ import annotations

import argparse

import numpy as np
import ray
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.rllib.examples.rl_modules.classes.action_masking_rlm import ActionMaskingTorchRLModule
from ray.tune.registry import register_env

from savmarl import fleet_v0
from savmarl.envs import RLlibMaskLayout


def make_env(config: dict) -> ParallelPettingZooEnv:
    """The zones-as-agents env in RLlib's masked layout; ``config`` holds savmarl env options."""
    return ParallelPettingZooEnv(RLlibMaskLayout(fleet_v0.parallel_env(**config)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    quick = parser.parse_args().quick
    hours, iterations = (4, 1) if quick else (24, 2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    register_env("savmarl_zones", make_env)
    env_options = {"scenario": "atlanta21", "mask_mode": "dict", "episode_hours": hours}
    batch = 2 * hours  # env steps (each holds every zone's): two episodes an update
    config = (
        PPOConfig()
        .environment("savmarl_zones", env_config=env_options)
        .env_runners(num_env_runners=0)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, *_, **__: "shared")
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    "shared": RLModuleSpec(
                        module_class=ActionMaskingTorchRLModule,
                        model_config={"fcnet_hiddens": [64, 64], "head_fcnet_hiddens": []},
                    )
                }
            )
        )
        .training(train_batch_size_per_learner=batch, minibatch_size=hours, num_epochs=2)
        .debugging(seed=0)
    )
    algorithm = config.build_algo()
    for _ in range(iterations):
        result = algorithm.train()
    steps = int(result["num_env_steps_sampled_lifetime"])
    illegal = greedy_illegal_actions(algorithm.get_module("shared"), env_options)
    algorithm.stop()
    ray.shutdown()
    assert illegal == 0, "the masked policy chose a forbidden destination"
    print(f"trained RLlib PPO, one masked policy shared by 21 zones, for {steps} sampled steps")


def greedy_illegal_actions(module, env_options: dict) -> int:
    """Play one episode with the module's greedy actions; the illegal actions it took."""
    env = make_env(env_options)
    observations, _ = env.reset(seed=1)
    illegal, over = 0, False
    while not over:
        agents = sorted(observations)
        batch = {
            "obs": {
                key: torch.as_tensor(np.stack([observations[a][key] for a in agents]))
                for key in ("observations", "action_mask")
            }
        }
        with torch.no_grad():
            logits = module.forward_inference(batch)["action_dist_inputs"]
        actions = dict(zip(agents, logits.argmax(dim=-1).tolist(), strict=True))
        observations, _, _, truncations, infos = env.step(actions)
        illegal += infos[agents[0]]["illegal_actions"]
        over = truncations["__all__"]
    return illegal


if __name__ == "__main__":
    main()
