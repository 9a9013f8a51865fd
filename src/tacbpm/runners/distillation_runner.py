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

from tacbpm.algorithms.distillation import DistillCfg, LatentDistillation
from tacbpm.checkpoints import read_checkpoint
from tacbpm.distributed import broadcast_module, init_distributed, report_checksum
from tacbpm.files import atomic_save
from tacbpm.models.latent_controller import LatentController
from tacbpm.runners.checkpoint import check_signature, env_signature
from tacbpm.runners.loop import RolloutLoop
from tacbpm.runners.teachers import FrozenActor


def tactile_slices(env: VecEnv, *, taxels: bool = False) -> list[tuple[int, int]]:
    """(start, stop) of the tactile channels of the student state (from the environment's layout).

    With ``taxels`` also the grids that follow the state in a taxel controller's input (all of them).
    """
    layout = env.obs_layout["student"]
    slices = [(s.start, s.stop) for key, s in layout.items() if key.startswith("tactile")]
    if taxels:
        state = max(s.stop for s in layout.values())
        slices.append((state, state + env.obs_layout["student_taxels"]["taxels"].stop))
    return slices


def taxel_grid(env: VecEnv) -> tuple[int, int, int]:
    """(pads, rows, cols) of the environment's taxel grids.

    Raises:
        ValueError: If the environment has no taxel grids (``env.tactile.taxels`` unset).
    """
    if env.taxel_grid is None:
        raise ValueError(
            "--model.tactile taxels needs the environment's taxel grids: set env.tactile.taxels "
            "(tacbpm-distill turns them on with the default grid)"
        )
    return env.taxel_grid


class DistillationRunner(RolloutLoop):
    """Distill ``teachers`` (one per object of the environment, strided) into a latent controller."""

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
        if env.num_envs % len(teachers):
            raise ValueError(f"{env.num_envs} worlds do not split evenly over {len(teachers)} teachers")
        self.env, self.cfg, self.device = env, cfg, device
        self.teachers, self.names = teachers, list(teacher_names)
        self.partition_names, self.progress_name = tuple(self.names), "distill"
        self.ids = [torch.arange(p, env.num_envs, len(teachers), device=env.device) for p in range(len(teachers))]
        obs = env.get_observations()
        self.signature = env_signature(env)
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
        self.multi_gpu = init_distributed(device)
        """torchrun job (rank, world size) or None; ranks average gradients and stay identical."""
        self.alg = LatentDistillation(
            student, cfg, num_envs=env.num_envs, device=device, distributed=self.multi_gpu is not None
        )
        self.log_dir, self.run_config, self.progress = log_dir, run_config or {}, progress
        self.env_steps = 0
        self.current_learning_iteration = 0
        """Next iteration to run."""

    def labels(self, obs: object) -> torch.Tensor:
        """Teacher actions for every world (each teacher labels its partition)."""
        label = torch.empty(self.env.num_envs, self.env.num_actions, device=self.device)
        for teacher, ids in zip(self.teachers, self.ids, strict=True):
            label[ids] = teacher(obs[ids])
        return label

    # ------------------------------------------------------------------ the loop's hooks (runners/loop.py)
    @property
    def num_steps(self) -> int:
        """Control steps per world and iteration."""
        return self.cfg.num_steps_per_env

    @property
    def save_interval(self) -> int:
        """Iterations between checkpoints."""
        return self.cfg.save_interval

    def begin(self) -> None:
        """Open the log; every rank starts from rank 0's student and statistics."""
        self.open_log()
        if self.multi_gpu is not None:
            broadcast_module(self.alg.student)
        self._gap = torch.zeros(len(self.names), device=self.device)

    def end(self, *, aborted: bool) -> None:
        """Close the log; under torchrun print the parameter checksum."""
        self.close_log()
        if self.multi_gpu is not None and not aborted:
            report_checksum(self.alg.student)

    def act(self, obs: TensorDict) -> torch.Tensor:
        """The student acts (DAgger); the teachers' labels of the same states are kept for :meth:`record`."""
        state = self.alg.student.state_of(obs)
        action = self.alg.act(state, obs["goal"], obs["object_cue"])
        label = self.labels(obs)
        k = len(self.names)  # world i belongs to teacher i % k (strided): per-teacher sums stay on the device
        self._gap += (action - label).square().sum(-1).view(-1, k).mean(0) / self.num_steps
        self._pending = (state, obs["goal"], obs["object_cue"], label)
        return action

    def record(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """The labelled states of this step (episode ends cut the smoothness term)."""
        state, goal, cue, label = self._pending
        self.alg.record(state, goal, cue, label, dones)

    def end_rollout(self, obs: TensorDict) -> None:
        """Nothing to bootstrap."""

    def update(self) -> dict:
        """The distillation epochs over the rollout; their losses."""
        return self.alg.update()

    def loss_scalars(self, losses: dict) -> dict[str, float]:
        """``Distill/*`` losses and the student-teacher action error per teacher."""
        scalars = {f"Distill/{k}": v for k, v in losses.items()}
        for name, gap in zip(self.names, self._gap.tolist(), strict=True):
            scalars[f"Distill/{name}/student_teacher_action_mse"] = gap
        self._gap.zero_()
        return scalars

    # ------------------------------------------------------------------ checkpoints and the bundle
    def bundle_meta(self) -> dict:
        """What a downstream user needs to check and rebuild the prior."""
        return {
            **self.signature,
            "student_layout": {k: [s.start, s.stop] for k, s in self.env.obs_layout["student"].items()},
            "teachers": {n: str(t.path) for n, t in zip(self.names, self.teachers, strict=True)},
            "no_tactile": self.cfg.no_tactile,
            "iteration": self.current_learning_iteration - 1,
            "env_steps": self.env_steps,
            "config": self.run_config,
        }

    def save(self, path: str) -> None:
        """Resumable checkpoint plus ``prior.pt`` next to it."""
        payload = {
            **self.checkpoint_header(),
            "kind": "distillation",
            "student_state_dict": self.alg.student.state_dict(),
            "optimizer_state_dict": self.alg.optimizer.state_dict(),
            "alg_iteration": self.alg.iteration,
            "teachers": self.names,
        }
        atomic_save(payload, path)
        self.alg.student.save_bundle(Path(path).parent / "prior.pt", self.bundle_meta())
        if self.writer is not None:
            self.writer.save_model(path, payload["iter"])

    def load(self, path: str, *, resume: bool = True) -> None:
        """Restore a distillation checkpoint.

        Raises:
            ValueError: If it is not a distillation checkpoint for these teachers and this environment.
        """
        payload = read_checkpoint(path, map_location=self.device)
        if payload.get("kind") != "distillation":
            raise ValueError(f"{path} is not a distillation checkpoint")
        if payload["teachers"] != self.names:
            raise ValueError(f"{path} distilled teachers {payload['teachers']}, not {self.names}")
        check_signature(
            payload["signature"], self.signature, groups=["student", "goal", "object_cue"], path=Path(path).name
        )
        self.alg.student.load_state_dict(payload["student_state_dict"])
        self.alg.optimizer.load_state_dict(payload["optimizer_state_dict"])
        if resume:
            self.restore_header(payload)
            self.alg.iteration = int(payload["alg_iteration"])
