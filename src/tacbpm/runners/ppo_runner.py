"""PPO training on rsl_rl's ``OnPolicyRunner``: MCAP logs, atomic checkpoints, exact resume, step budgets."""

from __future__ import annotations

from pathlib import Path

from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from tacbpm.distributed import init_distributed
from tacbpm.files import WriteError, write_failure
from tacbpm.models.model_cfg import serialize_model_cfg
from tacbpm.runners.loop import RolloutLoop


class PpoRunner(RolloutLoop, OnPolicyRunner):
    """rsl_rl's on-policy runner with the run bookkeeping a long GPU job needs.

    Differences from ``OnPolicyRunner.learn``: iterations count from the checkpoint's last completed
    one (resume continues with the next, never repeats it); training stops at ``max_iterations`` in
    total or at an env-step budget; checkpoints are written atomically and hold the optimizer,
    normalizers, RNG streams, environment curriculum, config and an environment signature; a tqdm
    bar replaces the per-iteration text block.
    """

    kind = "ppo"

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
        self.progress, self.progress_name = progress, self.cfg.get("run_name") or "train"
        self.num_steps, self.save_interval = self.cfg["num_steps_per_env"], self.cfg["save_interval"]
        self.reward_scale = self.cfg.get("reward_scale", 1.0)
        self.distributed = self.is_distributed

    def _configure_multi_gpu(self) -> None:
        """rsl_rl's setup, extended to CPU: NCCL on ``cuda:{LOCAL_RANK}``, gloo on CPU (torchrun env vars)."""
        multi_gpu = init_distributed(self.device)
        self.cfg["multi_gpu"] = multi_gpu
        self.is_distributed = multi_gpu is not None
        self.gpu_world_size = multi_gpu["world_size"] if multi_gpu else 1
        self.gpu_local_rank = multi_gpu["local_rank"] if multi_gpu else 0
        self.gpu_global_rank = multi_gpu["global_rank"] if multi_gpu else 0

    @property
    def log_dir(self) -> str | None:
        """The run folder (``None``: no logs or checkpoints, e.g. ranks > 0)."""
        return self.logger.log_dir

    @property
    def writer(self) -> object | None:
        """rsl_rl's log writer (our MCAP writer)."""
        return self.logger.writer

    def open_log(self) -> None:
        """rsl_rl's logger opens our MCAP writer and writes the code state (``<run>/git/<repo>.diff``).

        Raises:
            WriteError: If the code state cannot be written (rsl_rl's own write names no file: this names it).
        """
        try:
            self.logger.init_logging_writer()
        except OSError as err:
            if isinstance(err, WriteError) or err.filename:
                raise
            folder = Path(self.log_dir or ".") / "git"
            raise WriteError(
                f"could not write the run's code state (rsl_rl's git diff) in {folder}: {write_failure(err, folder)}"
            ) from err

    def close_log(self, *, aborted: bool) -> None:
        """Close (or abort) rsl_rl's log writer."""
        if aborted:
            self.logger.abort_logging_writer()
        else:
            self.logger.stop_logging_writer()

    def loss_scalars(self, losses: dict) -> dict[str, float]:
        """``Loss/*``, the learning rate and ``Policy/mean_std``."""
        scalars = {f"Loss/{k}": v for k, v in losses.items()}
        scalars["Loss/learning_rate"] = self.alg.learning_rate
        scalars["Policy/mean_std"] = self.alg.get_policy().output_std.mean().item()
        return scalars

    def checkpoint_meta(self) -> dict:
        """The observation groups and the actor's config (a PPO policy loads from these alone).

        ``infos`` too, as rsl_rl's runner writes it (its ``load`` returns it); :meth:`save` fills it when given.
        """
        actor_cfg = serialize_model_cfg(self.cfg["actor"])
        return {"obs_groups": self.cfg["obs_groups"], "actor_cfg": actor_cfg, "infos": None}

    def signature_groups(self, payload: dict) -> list[str]:
        """The groups the checkpoint's actor and critic read."""
        return sorted({g for gs in payload.get("obs_groups", self.cfg["obs_groups"]).values() for g in gs})
