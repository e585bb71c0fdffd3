"""SB3 MaskablePPO on the study's single planner, ``savmarl/FleetPlanner-v0``.

sb3-contrib reads the mask from the env's ``action_masks()``: the (n * A,) flattened boolean
mask of the ``MultiDiscrete([A] * n)`` action. ``import savmarl`` registers the env.

    python examples/sb3_maskable_ppo.py            # a few seconds of training
    python examples/sb3_maskable_ppo.py --quick    # a handful of steps (the clients test)
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.utils import get_action_masks

import savmarl

gym.register_envs(savmarl)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    quick = parser.parse_args().quick
    torch.set_num_threads(1)  # one thread is faster for this small MLP
    hours, steps = (8, 16) if quick else (24, 480)
    env = gym.make("savmarl/FleetPlanner-v0", scenario="atlanta21", episode_hours=hours)
    model = MaskablePPO("MlpPolicy", env, n_steps=hours * 2 if quick else 96, batch_size=16,
                        n_epochs=2, seed=0, verbose=0)  # fmt: skip
    model.learn(total_timesteps=steps)
    # one greedy episode with the masks
    vec = model.get_env()
    observation = vec.reset()
    total, illegal = 0.0, 0
    for _ in range(hours):
        masks = get_action_masks(vec)
        action, _ = model.predict(observation, action_masks=masks, deterministic=True)
        observation, reward, _, infos = vec.step(action)
        total += float(reward[0])
        illegal += int(infos[0]["illegal_actions"])
    assert illegal == 0, "a masked policy chose a forbidden destination"
    print(f"trained MaskablePPO for {steps} steps; greedy {hours} h return {total:.2f}, "
          f"{int(np.sum(env.unwrapped.action_masks()))} allowed choices now")  # fmt: skip


if __name__ == "__main__":
    main()
