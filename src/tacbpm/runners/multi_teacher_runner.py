"""Several PPO specialists trained in one simulation, one per strided partition of the worlds.

World ``i`` holds object ``i % K`` and belongs to teacher ``i % K`` (the strided layout the distillation
uses too). The K teachers are one batched actor-critic (:class:`~tacbpm.algorithms.batched_ppo.BatchedPPO`):
each has its own networks, normalizers, action std, learning rate and Adam state and is updated only on its
own samples, but all K act and learn in the same kernels; one ``env.step`` advances all of them. Every
checkpoint also writes ``teacher_<object>.pt`` files in rsl_rl's layout that load one by one
(:func:`tacbpm.checkpoints.split_checkpoint`).
"""

from __future__ import annotations

from pathlib import Path

import torch
from rsl_rl.env import VecEnv

from tacbpm.algorithms.batched_ppo import LOSS_NAMES, BatchedPPO, check_partitions
from tacbpm.checkpoints import split_checkpoint
from tacbpm.config import AgentCfg, ppo_train_dict
from tacbpm.distributed import init_distributed
from tacbpm.files import atomic_save_set
from tacbpm.models.model_cfg import serialize_model_cfg
from tacbpm.runners.loop import RolloutLoop


class MultiTeacherRunner(RolloutLoop):
    """Train one PPO teacher per object of ``env.cfg.scene.objects`` (strided partitions, one batched network)."""

    kind = "multi_teacher"
    partition_prefix = "Teacher"

    def __init__(
        self,
        env: VecEnv,
        agent: AgentCfg,
        *,
        log_dir: str | None,
        device: str = "cpu",
        run_config: dict | None = None,
        progress: bool = True,
    ) -> None:
        self.env, self.agent, self.device = env, agent, device
        self.log_dir, self.run_config, self.progress = log_dir, run_config or {}, progress
        self.names = list(dict.fromkeys(env.cfg.scene.objects))
        self.partition_names, self.progress_name = tuple(self.names), "teachers"
        self.num_steps, self.save_interval = agent.num_steps_per_env, agent.save_interval
        self.reward_scale = agent.reward_scale
        k = len(self.names)
        cfg = ppo_train_dict(agent, env, num_envs=check_partitions(env.num_envs, k))
        cfg["multi_gpu"] = init_distributed(device)
        """rsl_rl's multi-GPU dict under torchrun (gradients and KL averaged over ranks), else None."""
        self.distributed = cfg["multi_gpu"] is not None
        self.obs_groups, self.actor_cfg = cfg["obs_groups"], serialize_model_cfg(cfg["actor"])
        self.alg = BatchedPPO.construct_algorithm(env.get_observations(), env, cfg, device, k=k)

    def loss_scalars(self, losses: dict[str, torch.Tensor]) -> dict[str, float]:
        """``Teacher/<object>/Loss/*`` and ``Teacher/<object>/Policy/mean_std`` (one host read)."""
        scalars: dict[str, float] = {}
        values = torch.stack([losses[key] for key in LOSS_NAMES], -1).tolist()
        stds, rates = self.alg.model.std().mean(-1).flatten().tolist(), self.alg.learning_rate
        for p, name in enumerate(self.names):
            prefix = f"Teacher/{name}"
            for key, v in zip(LOSS_NAMES, values[p], strict=True):
                scalars[f"{prefix}/Loss/{key}"] = v
            scalars[f"{prefix}/Loss/learning_rate"] = rates[p]
            scalars[f"{prefix}/Policy/mean_std"] = stds[p]
        return scalars

    def checkpoint_meta(self) -> dict:
        """The teachers' observation groups and actor config (what each ``teacher_<object>.pt`` needs)."""
        return {"obs_groups": self.obs_groups, "actor_cfg": self.actor_cfg}

    def after_save(self, path: Path, payload: dict) -> None:
        """One rsl_rl PPO checkpoint per teacher next to the run checkpoint (without RNG streams), as one set.

        The set is written whole or not at all (:func:`~tacbpm.files.atomic_save_set`): a kill mid-save leaves the
        previous iteration's teachers, never four of one iteration and four of the next.
        """
        teachers = split_checkpoint(payload)
        atomic_save_set({path.parent / f"teacher_{name}.pt": teacher for name, teacher in teachers.items()})
