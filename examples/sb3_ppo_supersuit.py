"""SB3 PPO through SuperSuit: the zones as agents, one shared policy (parameter sharing).

SuperSuit turns the PettingZoo parallel env into a vector env with one slot per zone, the
PettingZoo tutorials' way to share one policy between agents. The observation holds the
zone's one-hot identity. SB3's PPO takes no mask: a forbidden choice is applied as "stay" and
counted in ``info["illegal_actions"]``.

    python examples/sb3_ppo_supersuit.py            # a few seconds of training
    python examples/sb3_ppo_supersuit.py --quick    # a handful of steps (the clients test)
"""

from __future__ import annotations

import argparse

import supersuit
import torch
from stable_baselines3 import PPO

from savmarl import fleet_v0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    quick = parser.parse_args().quick
    torch.set_num_threads(1)  # one thread is faster for this small MLP
    hours, rounds = (4, 1) if quick else (24, 4)
    env = fleet_v0.parallel_env(scenario="atlanta21", mask_mode="info", episode_hours=hours)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)  # 21 slots, one per zone
    vec = supersuit.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    n_steps = hours  # one episode per update: 21 zones x hours transitions
    torch.manual_seed(0)  # SuperSuit's vec env has no seed(), which PPO(seed=...) would call
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=hours * 21 // 2 if quick else 126,
                n_epochs=2, verbose=0)  # fmt: skip
    model.learn(total_timesteps=rounds * n_steps * vec.num_envs)
    print(f"trained PPO with one policy shared by {vec.num_envs} zones for "
          f"{model.num_timesteps} zone-steps")  # fmt: skip
    vec.close()


if __name__ == "__main__":
    main()
