"""A BenchMARL task for the zones as agents, trained with MAPPO (or IPPO, IQL, QMIX).

BenchMARL runs PettingZoo envs through TorchRL's ``PettingZooWrapper``, so the task only says
how to build the env: the Dict observation's ``action_mask`` becomes the group's mask, the
global ``state()`` feeds the centralised critics and mixers, and the flat infos become tensors.

    python examples/benchmarl_task.py                     # MAPPO for a few seconds
    python examples/benchmarl_task.py --algorithm qmix    # or ippo, iql
    python examples/benchmarl_task.py --quick             # a handful of steps (the clients test)

BenchMARL 1.5.2 is installed with ``--no-deps`` (examples/requirements-benchmarl.txt): its
torchvision and av serve videos only.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable

import torch
from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig
from benchmarl.environments.pettingzoo.common import PettingZooClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from savmarl import fleet_v0

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "iql": IqlConfig, "qmix": QmixConfig}


class SavmarlZonesTask(PettingZooClass):
    """savmarl's zones as one BenchMARL group; ``config`` holds savmarl env options."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device
    ) -> Callable[[], EnvBase]:
        options = dict(self.config)
        return lambda: PettingZooWrapper(
            fleet_v0.parallel_env(**options),
            categorical_actions=True,
            use_mask=False,  # the zones never leave an episode
            return_state=True,
            seed=seed,
            device=device,
        )

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_state(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self.config["episode_hours"]

    @staticmethod
    def env_name() -> str:
        return "savmarl"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a handful of steps only")
    parser.add_argument("--algorithm", choices=sorted(ALGORITHMS), default="mappo")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one thread is faster for these small MLPs
    hours, batches = (4, 1) if args.quick else (24, 4)
    task = SavmarlZonesTask(
        name="ZONES",
        config={"scenario": "atlanta21", "mask_mode": "dict", "episode_hours": hours},
    )
    experiment_config = ExperimentConfig.get_from_yaml()
    frames = 2 * hours
    for name, value in {
        "sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu",
        "max_n_frames": frames * batches, "max_n_iters": None,
        "on_policy_collected_frames_per_batch": frames, "on_policy_n_envs_per_worker": 1,
        "on_policy_n_minibatch_iters": 2, "on_policy_minibatch_size": hours,
        "off_policy_collected_frames_per_batch": frames, "off_policy_n_envs_per_worker": 1,
        "off_policy_n_optimizer_steps": 2, "off_policy_train_batch_size": hours,
        "off_policy_memory_size": 10 * frames, "off_policy_init_random_frames": 0,
        "evaluation": False, "render": False, "loggers": [], "create_json": False,
        "checkpoint_interval": 0, "checkpoint_at_end": False,
    }.items():  # fmt: skip
        setattr(experiment_config, name, value)
    with tempfile.TemporaryDirectory() as folder:
        experiment_config.save_folder = folder
        experiment = Experiment(
            task=task,
            algorithm_config=ALGORITHMS[args.algorithm].get_from_yaml(),
            model_config=MlpConfig.get_from_yaml(),
            critic_model_config=MlpConfig.get_from_yaml(),
            seed=0,
            config=experiment_config,
        )
        experiment.run()
        frames_done = experiment.total_frames
    print(f"trained BenchMARL {args.algorithm.upper()} on savmarl's zones for {frames_done} frames")


if __name__ == "__main__":
    main()
