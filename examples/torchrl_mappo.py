"""TorchRL MAPPO on the zones as agents: one shared actor, one centralised critic.

``PettingZooWrapper`` takes the parallel env as it is: the agents ``zone_0 ... zone_{n-1}``
form one group, the Dict observation's ``action_mask`` becomes the group's mask, and the flat,
numeric infos become tensors under ``(group, "info")``. The actor samples from a masked
categorical, so no zone picks a forbidden destination.

    python examples/torchrl_mappo.py            # a few seconds of training
    python examples/torchrl_mappo.py --quick    # a handful of steps (the clients test)
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import SyncDataCollector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from savmarl import fleet_v0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    quick = parser.parse_args().quick
    torch.manual_seed(0)
    torch.set_num_threads(1)  # one thread is faster for these small MLPs
    hours, iterations = (4, 1) if quick else (24, 4)
    base = fleet_v0.parallel_env(scenario="atlanta21", mask_mode="dict", episode_hours=hours)
    env = PettingZooWrapper(base, use_mask=True, categorical_actions=True, seed=0)
    (group,) = env.group_map  # "zone": every zone agent in one group
    n_agents = len(env.group_map[group])
    observation = (group, "observation", "observation")
    width = env.observation_spec[observation].shape[-1]
    n_actions = env.full_action_spec[group, "action"].space.n

    actor_net = MultiAgentMLP(width, n_actions, n_agents, centralised=False, share_params=True,
                              depth=2, num_cells=64, activation_class=nn.Tanh)  # fmt: skip
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[observation], out_keys=[(group, "logits")]),
        in_keys={"logits": (group, "logits"), "mask": (group, "action_mask")},
        out_keys=[(group, "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=(group, "action_log_prob"),
    )
    # MAPPO: the critic sees every zone's observation
    critic_net = MultiAgentMLP(width, 1, n_agents, centralised=True, share_params=True,
                               depth=2, num_cells=64, activation_class=nn.Tanh)  # fmt: skip
    critic = TensorDictModule(critic_net, in_keys=[observation], out_keys=[(group, "state_value")])

    loss = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.01)
    loss.set_keys(
        reward=(group, "reward"),
        action=(group, "action"),
        sample_log_prob=(group, "action_log_prob"),
        value=(group, "state_value"),
        done=(group, "done"),
        terminated=(group, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.9)
    optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)

    frames = 2 * hours  # two episodes a batch
    collector = SyncDataCollector(env, actor, frames_per_batch=frames,
                                  total_frames=frames * iterations)  # fmt: skip
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(),
                          batch_size=hours)  # fmt: skip
    illegal = 0
    for batch in collector:
        illegal += int(batch["next", group, "info", "illegal_actions"].sum())
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)  # fmt: skip
        buffer.extend(batch.reshape(-1))
        for _ in range(2):
            for _ in range(frames // hours):
                values = loss(buffer.sample())
                total = values["loss_objective"] + values["loss_critic"] + values["loss_entropy"]
                optimiser.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optimiser.step()
        collector.update_policy_weights_()
        reward = batch["next", group, "reward"].mean().item()
    collector.shutdown()
    assert illegal == 0, "the masked actor chose a forbidden destination"
    print(f"trained MAPPO on {n_agents} zones for {frames * iterations} env steps; "
          f"last batch's mean hourly reward {reward:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
