"""PPO training on rsl_rl's ``OnPolicyRunner``: MCAP logs, atomic checkpoints, exact resume, step budgets."""

from __future__ import annotations

from pathlib import Path

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from tacbpm.checkpoints import read_checkpoint
from tacbpm.distributed import init_distributed, report_checksum
from tacbpm.files import atomic_save
from tacbpm.models.model_cfg import serialize_model_cfg
from tacbpm.runners.checkpoint import check_signature, env_signature
from tacbpm.runners.loop import RolloutLoop


class PpoRunner(RolloutLoop, OnPolicyRunner):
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

    def _configure_multi_gpu(self) -> None:
        """rsl_rl's setup, extended to CPU: NCCL on ``cuda:{LOCAL_RANK}``, gloo on CPU (torchrun env vars)."""
        multi_gpu = init_distributed(self.device)
        self.cfg["multi_gpu"] = multi_gpu
        self.is_distributed = multi_gpu is not None
        self.gpu_world_size = multi_gpu["world_size"] if multi_gpu else 1
        self.gpu_local_rank = multi_gpu["local_rank"] if multi_gpu else 0
        self.gpu_global_rank = multi_gpu["global_rank"] if multi_gpu else 0

    # ------------------------------------------------------------------ the loop's hooks (runners/loop.py)
    @property
    def num_steps(self) -> int:
        """Control steps per world and iteration."""
        return self.cfg["num_steps_per_env"]

    @property
    def save_interval(self) -> int:
        """Iterations between checkpoints."""
        return self.cfg["save_interval"]

    @property
    def log_dir(self) -> str | None:
        """The run folder (``None``: no logs or checkpoints, e.g. ranks > 0)."""
        return self.logger.log_dir

    @property
    def writer(self) -> object | None:
        """rsl_rl's log writer (our MCAP writer)."""
        return self.logger.writer

    @property
    def progress_name(self) -> str:
        """Label of the progress bar."""
        return self.cfg.get("run_name") or "train"

    def begin(self) -> None:
        """Training mode, rank 0's networks on every rank, the log opened."""
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()

    def end(self, *, aborted: bool) -> None:
        """Close (or abort) the log; under torchrun print the parameter checksum."""
        if aborted:
            self.logger.abort_logging_writer()
            return
        self.logger.stop_logging_writer()
        if self.is_distributed:
            report_checksum(self.alg.get_policy())

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Sampled actions (rsl_rl records the transition)."""
        return self.alg.act(obs)

    def record(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """The step's rewards (scaled for the learner), dones and time-outs."""
        self.alg.process_env_step(obs, rewards * self.cfg.get("reward_scale", 1.0), dones, extras)

    def end_rollout(self, obs: TensorDict) -> None:
        """Returns and advantages."""
        self.alg.compute_returns(obs)

    def update(self) -> dict:
        """rsl_rl's PPO update; its mean losses."""
        return self.alg.update()

    def loss_scalars(self, losses: dict) -> dict[str, float]:
        """``Loss/*``, the learning rate and ``Policy/mean_std``."""
        scalars = {f"Loss/{k}": v for k, v in losses.items()}
        scalars["Loss/learning_rate"] = self.alg.learning_rate
        scalars["Policy/mean_std"] = self.alg.get_policy().output_std.mean().item()
        return scalars

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str, infos: dict | None = None) -> None:
        """Atomically write everything a resume needs (see the class docstring)."""
        payload = self.alg.save()
        payload.update(
            self.checkpoint_header(),
            infos=infos,
            obs_groups=self.cfg["obs_groups"],
            actor_cfg=serialize_model_cfg(self.cfg["actor"]),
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
            self.restore_header(payload)
        return payload.get("infos") or {}
