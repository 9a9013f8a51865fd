"""Runner of the online multi-teacher distillation (rsl_rl's runner pattern, our algorithm).

Worlds are assigned to teachers in the strided layout (world ``i`` -> teacher ``i % K``, the object
layout of the environment). Every step the student acts; each teacher labels its worlds. Checkpoints
(``model_<it>.pt``, atomic, resumable) and the prior bundle (``prior.pt``) are written every
``save_interval`` iterations and at the end.
"""

from __future__ import annotations

from pathlib import Path

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm.algorithms.batched_ppo import check_partitions
from tacbpm.algorithms.distillation import DistillCfg, LatentDistillation
from tacbpm.distributed import init_distributed
from tacbpm.models.latent_controller import LatentController
from tacbpm.runners.checkpoint import env_signature
from tacbpm.runners.layout import tactile_slices, taxel_grid
from tacbpm.runners.loop import RolloutLoop
from tacbpm.runners.teachers import FrozenActor


class DistillationRunner(RolloutLoop):
    """Distill ``teachers`` (one per object of the environment, strided) into a latent controller."""

    kind = "distillation"
    partition_prefix = "Distill"

    def __init__(
        self,
        env: VecEnv,
        cfg: DistillCfg,
        teachers: list[FrozenActor],
        teacher_names: list[str],
        *,
        log_dir: str | None,
        device: str = "cpu",
        run_config: dict | None = None,
        progress: bool = True,
    ) -> None:
        cfg.validate(env.num_envs)
        objects = list(dict.fromkeys(env.cfg.scene.objects))
        if objects != list(teacher_names):
            raise ValueError(f"environment objects {objects} must be the teachers' objects {teacher_names}, in order")
        check_partitions(env.num_envs, len(teachers))
        self.env, self.cfg, self.device = env, cfg, device
        self.log_dir, self.run_config, self.progress = log_dir, run_config or {}, progress
        self.teachers, self.names = teachers, list(teacher_names)
        self.partition_names, self.progress_name = tuple(self.names), "distill"
        self.num_steps, self.save_interval = cfg.num_steps_per_env, cfg.save_interval
        self.ids = [torch.arange(p, env.num_envs, len(teachers), device=env.device) for p in range(len(teachers))]
        obs = env.get_observations()
        grid = taxel_grid(env) if cfg.latent.tactile == "taxels" else None
        student = LatentController(
            state_dim=obs["student"].shape[-1],
            goal_dim=obs["goal"].shape[-1],
            cue_dim=obs["object_cue"].shape[-1],
            action_dim=env.num_actions,
            cfg=cfg.latent,
            zero_channels=tactile_slices(env, taxels=grid is not None) if cfg.no_tactile else None,
            taxel_grid=grid,
        )
        self.distributed = init_distributed(device) is not None
        """A torchrun job: ranks average gradients and stay identical."""
        self.alg = LatentDistillation(
            student,
            cfg,
            num_envs=env.num_envs,
            device=device,
            teacher=self.labels,
            partitions=len(teachers),
            distributed=self.distributed,
        )

    def labels(self, obs: TensorDict) -> torch.Tensor:
        """Teacher actions for every world (each teacher labels its partition)."""
        label = torch.empty(self.env.num_envs, self.env.num_actions, device=self.device)
        for teacher, ids in zip(self.teachers, self.ids, strict=True):
            label[ids] = teacher(obs[ids])
        return label

    def loss_scalars(self, losses: dict) -> dict[str, float]:
        """``Distill/*`` losses and the student-teacher action error per teacher."""
        gaps = losses.pop("student_teacher_action_mse").tolist()
        scalars = {f"Distill/{k}": v for k, v in losses.items()}
        for name, gap in zip(self.names, gaps, strict=True):
            scalars[f"Distill/{name}/student_teacher_action_mse"] = gap
        return scalars

    def signature_groups(self, payload: dict) -> list[str]:
        """The student's inputs."""
        return ["student", "goal", "object_cue"]

    def bundle_meta(self) -> dict:
        """What a downstream user needs to check and rebuild the prior."""
        return {
            **env_signature(self.env),
            "student_layout": {k: [s.start, s.stop] for k, s in self.env.obs_layout["student"].items()},
            "teachers": {n: str(t.path) for n, t in zip(self.names, self.teachers, strict=True)},
            "no_tactile": self.cfg.no_tactile,
            "iteration": self.current_learning_iteration - 1,
            "env_steps": self.env_steps,
            "config": self.run_config,
        }

    def after_save(self, path: Path, payload: dict) -> None:
        """The prior bundle ``prior.pt`` next to the checkpoint."""
        self.alg.student.save_bundle(path.parent / "prior.pt", self.bundle_meta())
