"""Runner of the online multi-teacher distillation (rsl_rl's runner pattern, our algorithm).

Worlds are assigned to teachers in the strided layout (world ``i`` -> teacher ``i % K``, the object
layout of the environment). Every step the student acts; each teacher labels its worlds. Checkpoints
(``model_<it>.pt``, atomic, resumable) and the prior bundle (``prior.pt``) are written every
``save_interval`` iterations and at the end.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import torch
from rsl_rl.env import VecEnv

from tacbpm.algorithms.distillation import DistillCfg, LatentDistillation
from tacbpm.distributed import broadcast_module, init_distributed, report_checksum
from tacbpm.files import atomic_save, read_checkpoint
from tacbpm.logging.mcap_log import McapLogWriter
from tacbpm.models.latent_controller import LatentController
from tacbpm.runners.checkpoint import check_signature, env_signature, rng_state, set_rng_state
from tacbpm.runners.progress import (
    EpisodeReturns,
    ProgressBar,
    budget_exhausted,
    env_episode_log,
    perf_scalars,
    warn_nonfinite_actions,
    write_scalars,
)
from tacbpm.runners.teachers import FrozenActor


def tactile_slices(env: VecEnv) -> list[tuple[int, int]]:
    """(start, stop) of the tactile channels of the student state (from the environment's layout)."""
    layout = env.obs_layout["student"]
    return [(s.start, s.stop) for key, s in layout.items() if key.startswith("tactile")]


class DistillationRunner:
    """Distill ``teachers`` (one per object of the environment, strided) into a latent controller."""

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
        self.ids = [torch.arange(p, env.num_envs, len(teachers), device=env.device) for p in range(len(teachers))]
        obs = env.get_observations()
        self.signature = env_signature(env)
        student = LatentController(
            state_dim=obs["student"].shape[-1],
            goal_dim=obs["goal"].shape[-1],
            cue_dim=obs["object_cue"].shape[-1],
            action_dim=env.num_actions,
            cfg=cfg.latent,
            zero_channels=tactile_slices(env) if cfg.no_tactile else None,
        )
        self.multi_gpu = init_distributed(device)
        """torchrun job (rank, world size) or None; ranks average gradients and stay identical."""
        self.alg = LatentDistillation(
            student, cfg, num_envs=env.num_envs, device=device, distributed=self.multi_gpu is not None
        )
        self.log_dir, self.run_config, self.progress = log_dir, run_config or {}, progress
        self.writer: McapLogWriter | None = None
        self.env_steps = 0
        self.current_learning_iteration = 0
        """Next iteration to run."""
        self._warned_nan = False

    def labels(self, obs: object) -> torch.Tensor:
        """Teacher actions for every world (each teacher labels its partition)."""
        label = torch.empty(self.env.num_envs, self.env.num_actions, device=self.device)
        for teacher, ids in zip(self.teachers, self.ids, strict=True):
            label[ids] = teacher(obs[ids])
        return label

    def learn(self, max_iterations: int, max_env_steps: int = 0, max_wall_time: float = 0.0) -> None:
        """Distill until ``max_iterations`` in total (or the env-step budget)."""
        wall_start = time.time()
        env, alg, T = self.env, self.alg, self.cfg.num_steps_per_env
        if self.log_dir is not None:
            self.writer = McapLogWriter(self.log_dir)
            self.writer.store_config(env.cfg, self.run_config)
        obs = env.get_observations().to(self.device)
        if self.multi_gpu is not None:
            broadcast_module(alg.student)  # every rank starts from rank 0's networks and statistics
        bar = ProgressBar(
            total=max_iterations, initial=self.current_learning_iteration, desc="distill", enabled=self.progress
        )
        returns = EpisodeReturns(env.num_envs, self.device)
        it = self.current_learning_iteration - 1
        try:
            for it in range(self.current_learning_iteration, max_iterations):
                if budget_exhausted(
                    env_steps=self.env_steps,
                    max_env_steps=max_env_steps,
                    wall_start=wall_start,
                    max_wall_time=max_wall_time,
                ):
                    break
                start = time.time()
                k = len(self.names)
                gap = torch.zeros(k, device=self.device)
                with torch.inference_mode():
                    for _ in range(T):
                        action = alg.act(obs["student"], obs["goal"], obs["object_cue"])
                        label = self.labels(obs)
                        # world i belongs to teacher i % k (strided): per-teacher sums stay on the device
                        gap += (action - label).square().sum(-1).view(-1, k).mean(0) / T
                        state, goal, cue = obs["student"], obs["goal"], obs["object_cue"]
                        obs, rewards, dones, _ = env.step(action.to(env.device))
                        obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                        returns.step(obs, rewards, dones)
                        alg.record(state, goal, cue, label, dones)
                collect_time = time.time() - start
                start = time.time()
                losses = alg.update()
                learn_time = time.time() - start
                self.env_steps += T * env.num_envs
                self.current_learning_iteration = it + 1
                scalars = self._log(it, losses, gap, returns, collect_time, learn_time)
                bar.update(
                    fps=scalars["Perf/total_fps"],
                    reward=None,
                    success=scalars.get("Attempts/success_rate"),
                    env_steps=self.env_steps,
                )
                if self.log_dir is not None and (it + 1) % self.cfg.save_interval == 0:
                    self.save(os.path.join(self.log_dir, f"model_{it}.pt"))
            if self.log_dir is not None and it >= 0:
                self.save(os.path.join(self.log_dir, f"model_{it}.pt"))
        finally:
            bar.close()
            if self.writer is not None:
                self.writer.stop()
        if self.multi_gpu is not None:
            report_checksum(alg.student)

    def _log(
        self, it: int, losses: dict, gap: torch.Tensor, returns: EpisodeReturns, collect_time: float, learn_time: float
    ) -> dict[str, float]:
        """Losses, the student-teacher action gap and the student's episode statistics per teacher partition."""
        scalars = {f"Distill/{k}": v for k, v in losses.items()}
        env_total, env_parts = env_episode_log(self.env, len(self.names))
        for p, (name, g) in enumerate(zip(self.names, gap.tolist(), strict=True)):
            scalars[f"Distill/{name}/student_teacher_action_mse"] = g
            for key, v in env_parts[p].items():
                scalars[f"Distill/{name}/{key}"] = v
        scalars.update(returns.pop()[0])
        scalars.update(env_total)
        scalars.update(
            perf_scalars(self.cfg.num_steps_per_env * self.env.num_envs, collect_time, learn_time, self.env_steps)
        )
        self._warned_nan = warn_nonfinite_actions(scalars, self._warned_nan)
        write_scalars(self.writer, scalars, it)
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
            "kind": "distillation",
            "student_state_dict": self.alg.student.state_dict(),
            "optimizer_state_dict": self.alg.optimizer.state_dict(),
            "iter": self.current_learning_iteration - 1,
            "alg_iteration": self.alg.iteration,
            "env_steps": self.env_steps,
            "signature": self.signature,
            "teachers": self.names,
            "config": self.run_config,
            "env_state": self.env.state_dict() if hasattr(self.env, "state_dict") else {},
            "rng": rng_state(self.env),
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
            self.current_learning_iteration = int(payload["iter"]) + 1
            self.alg.iteration = int(payload["alg_iteration"])
            self.env_steps = int(payload["env_steps"])
            if hasattr(self.env, "load_state_dict"):
                self.env.load_state_dict(payload.get("env_state", {}))
            set_rng_state(payload["rng"], self.env)
