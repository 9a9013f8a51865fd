"""PPO training on rsl_rl's ``OnPolicyRunner``: MCAP logs, atomic checkpoints, exact resume, step budgets."""

from __future__ import annotations

import os
import time
from pathlib import Path

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from tacbpm.distributed import init_distributed, report_checksum
from tacbpm.files import atomic_save, read_checkpoint
from tacbpm.models.model_cfg import serialize_model_cfg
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


class PpoRunner(OnPolicyRunner):
    """rsl_rl's on-policy runner with the run bookkeeping a long GPU job needs.

    Differences from ``OnPolicyRunner.learn``: iterations count from the checkpoint's last completed
    one (resume continues with the next, never repeats it); training stops at ``max_iterations`` in
    total or at an env-step budget; checkpoints are written atomically and hold the optimizer,
    normalizers, RNG streams, environment curriculum, config and an environment signature; a tqdm
    bar replaces the per-iteration text block.
    """

    def __init__(
        self,
        env: VecEnv,
        train_cfg: dict,
        log_dir: str | None,
        device: str = "cpu",
        *,
        run_config: dict | None = None,
        progress: bool = True,
    ) -> None:
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        self.run_config = run_config or {}
        """Resolved configuration stored with every checkpoint."""
        self.progress = progress
        self.env_steps = 0
        """Environment steps collected so far (over resumes)."""
        self.current_learning_iteration = 0
        """Next iteration to run."""
        self._warned_nan = False

    def _configure_multi_gpu(self) -> None:
        """rsl_rl's setup, extended to CPU: NCCL on ``cuda:{LOCAL_RANK}``, gloo on CPU (torchrun env vars)."""
        multi_gpu = init_distributed(self.device)
        self.cfg["multi_gpu"] = multi_gpu
        self.is_distributed = multi_gpu is not None
        self.gpu_world_size = multi_gpu["world_size"] if multi_gpu else 1
        self.gpu_local_rank = multi_gpu["local_rank"] if multi_gpu else 0
        self.gpu_global_rank = multi_gpu["global_rank"] if multi_gpu else 0

    # ------------------------------------------------------------------ training loop
    def learn(self, max_iterations: int, max_env_steps: int = 0, max_wall_time: float = 0.0) -> None:  # type: ignore[override]
        """Train until ``max_iterations`` iterations in total (or ``max_env_steps`` collected steps)."""
        wall_start = time.time()
        env, alg, cfg = self.env, self.alg, self.cfg
        steps_per_it = cfg["num_steps_per_env"] * env.num_envs
        obs = env.get_observations().to(self.device)
        alg.train_mode()
        if self.is_distributed:
            alg.broadcast_parameters()  # every rank starts from rank 0's networks
        self.logger.init_logging_writer()
        writer = self.logger.writer
        bar = ProgressBar(
            total=max_iterations,
            initial=self.current_learning_iteration,
            desc=cfg.get("run_name") or "train",
            enabled=self.progress,
        )
        returns = EpisodeReturns(env.num_envs, self.device)
        scale = cfg.get("reward_scale", 1.0)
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
                with torch.inference_mode():
                    for _ in range(cfg["num_steps_per_env"]):
                        actions = alg.act(obs)
                        obs, rewards, dones, extras = env.step(actions.to(env.device))
                        obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                        returns.step(obs, rewards, dones)
                        alg.process_env_step(obs, rewards * scale, dones, extras)
                    collect_time = time.time() - start
                    start = time.time()
                    alg.compute_returns(obs)
                loss_dict = alg.update()
                learn_time = time.time() - start
                self.env_steps += steps_per_it
                self.current_learning_iteration = it + 1
                scalars = self._log(it, collect_time, learn_time, loss_dict, returns)
                bar.update(
                    fps=scalars["Perf/total_fps"],
                    reward=scalars.get("Train/mean_reward"),
                    success=scalars.get("Attempts/success_rate"),
                    env_steps=self.env_steps,
                )
                if writer is not None and (it + 1) % cfg["save_interval"] == 0:
                    self.save(os.path.join(self.logger.log_dir, f"model_{it}.pt"))
            if writer is not None and it >= 0:
                self.save(os.path.join(self.logger.log_dir, f"model_{it}.pt"))
        except BaseException:
            self.logger.abort_logging_writer()
            raise
        finally:
            bar.close()
        self.logger.stop_logging_writer()
        if self.is_distributed:
            report_checksum(alg.get_policy())

    def _log(
        self, it: int, collect_time: float, learn_time: float, loss_dict: dict, returns: EpisodeReturns
    ) -> dict[str, float]:
        """Write this iteration's scalars to the MCAP log; returns them (the one host read of the iteration)."""
        scalars = {f"Loss/{k}": v for k, v in loss_dict.items()}
        scalars["Loss/learning_rate"] = self.alg.learning_rate
        scalars["Policy/mean_std"] = self.alg.get_policy().output_std.mean().item()
        scalars.update(
            perf_scalars(self.cfg["num_steps_per_env"] * self.env.num_envs, collect_time, learn_time, self.env_steps)
        )
        scalars.update(returns.pop()[0])
        scalars.update(env_episode_log(self.env)[0])
        self._warned_nan = warn_nonfinite_actions(scalars, self._warned_nan)
        write_scalars(self.logger.writer, scalars, it)
        return scalars

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str, infos: dict | None = None) -> None:
        """Atomically write everything a resume needs (see the class docstring)."""
        payload = self.alg.save()
        payload.update(
            iter=self.current_learning_iteration - 1,
            infos=infos,
            env_steps=self.env_steps,
            config=self.run_config,
            signature=env_signature(self.env),
            obs_groups=self.cfg["obs_groups"],
            actor_cfg=serialize_model_cfg(self.cfg["actor"]),
            env_state=self.env.state_dict() if hasattr(self.env, "state_dict") else {},
            rng=rng_state(self.env),
            kind="ppo",
        )
        atomic_save(payload, path)
        self.logger.save_model(path, self.current_learning_iteration - 1)

    def load(
        self,
        path: str,
        load_cfg: dict | None = None,
        strict: bool = True,
        map_location: str | None = None,
        *,
        resume: bool = True,
    ) -> dict:
        """Load a checkpoint; with ``resume`` also the iteration, step count, curriculum and RNG streams.

        Raises:
            ValueError: If the checkpoint belongs to another task or has other dimensions.
        """
        payload = read_checkpoint(path, map_location=map_location or self.device)
        if payload.get("kind", "ppo") != "ppo":
            raise ValueError(f"{path} is a '{payload.get('kind')}' checkpoint, not a PPO policy")
        groups = sorted({g for gs in payload.get("obs_groups", self.cfg["obs_groups"]).values() for g in gs})
        check_signature(payload["signature"], env_signature(self.env), groups=groups, path=Path(path).name)
        self.alg.load(payload, load_cfg, strict)
        if resume:
            self.current_learning_iteration = int(payload["iter"]) + 1
            self.env_steps = int(payload.get("env_steps", 0))
            if hasattr(self.env, "load_state_dict"):
                self.env.load_state_dict(payload.get("env_state", {}))
            if "rng" in payload:
                set_rng_state(payload["rng"], self.env)
        return payload.get("infos") or {}
