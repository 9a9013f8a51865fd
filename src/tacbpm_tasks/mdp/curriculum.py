"""Goal-angle curriculum per partition of the worlds, advanced by the success rate per attempt, on the device.

An *attempt* is one goal: it ends when the goal is reached (a success) or abandoned (drop, goal time-out,
episode end, physics reset: a failure). Each partition (all worlds, or the worlds of one object: the
strided teacher partitions) has its own largest goal angle; a decision is taken once the partition has
finished ``max(cfg.window, cfg.attempts_per_world × its worlds)`` attempts since the last one, so at 8192
worlds a decision still rests on thousands of attempts, not on the few that end in one control step.
Everything stays on the device (no host reads): the environment calls :meth:`record` every step.
"""

from __future__ import annotations

import math

import torch

from tacbpm_tasks.config import CurriculumCfg


class GoalCurriculum:
    """Largest goal angle and success tolerance per partition, widened as attempts succeed.

    Every method and baseline sees the same rule: it depends only on the success rate per attempt.
    """

    def __init__(
        self, cfg: CurriculumCfg, final_tolerance: float, partition: torch.Tensor, num_partitions: int
    ) -> None:
        """One curriculum per partition, all starting at the start angle.

        Args:
            cfg: Curriculum settings.
            final_tolerance: Success tolerance [rad] at the end of the curriculum (the evaluation value).
            partition: Partition index of each world, shape (num_envs,), long.
            num_partitions: Number of partitions.
        """
        self.cfg = cfg
        self.final_tolerance = final_tolerance
        self.partition = partition
        """Partition of each world, (N,)."""
        dev = partition.device
        worlds = torch.bincount(partition, minlength=num_partitions).float()
        self._window = torch.clamp(worlds * cfg.attempts_per_world, min=float(cfg.window))
        """Attempts per decision, per partition, (K,)."""
        start = cfg.start_angle if cfg.enabled else math.pi
        self.max_angle = torch.full((num_partitions,), start, device=dev)
        """Current largest goal angle [rad] per partition, (K,)."""
        self._attempts = torch.zeros(num_partitions, device=dev)
        self._success = torch.zeros(num_partitions, device=dev)

    @property
    def num_partitions(self) -> int:
        """Number of partitions K."""
        return self.max_angle.shape[0]

    @property
    def progress(self) -> torch.Tensor:
        """Fraction of the way from the start angle to the largest angle per partition, in [0, 1], (K,)."""
        if not self.cfg.enabled:
            return torch.ones_like(self.max_angle)
        span = self.cfg.max_angle - self.cfg.start_angle
        if span <= 0:
            return torch.ones_like(self.max_angle)
        return ((self.max_angle - self.cfg.start_angle) / span).clamp(0.0, 1.0)

    @property
    def tolerance(self) -> torch.Tensor:
        """Success tolerance [rad] per partition: the start tolerance at the start, the final one at the end, (K,)."""
        if not self.cfg.enabled:
            return torch.full_like(self.max_angle, self.final_tolerance)
        start = max(self.cfg.start_tolerance, self.final_tolerance)
        return start + (self.final_tolerance - start) * self.progress

    def world_max_angle(self) -> torch.Tensor:
        """Largest goal angle [rad] of each world's partition, (N,)."""
        return self.max_angle[self.partition]

    def world_tolerance(self) -> torch.Tensor:
        """Success tolerance [rad] of each world's partition, (N,)."""
        return self.tolerance[self.partition]

    def record(self, attempt_end: torch.Tensor, success: torch.Tensor) -> None:
        """Count the attempts that ended this step (``success``: those that reached the goal); maybe decide.

        Args:
            attempt_end: Bool, (N,): an attempt ended in this world.
            success: Bool, (N,): it ended by reaching the goal (a subset of ``attempt_end``).
        """
        if not self.cfg.enabled:
            return
        self._attempts.index_add_(0, self.partition, attempt_end.float())
        self._success.index_add_(0, self.partition, (success & attempt_end).float())
        decide = self._attempts >= self._window
        rate = self._success / self._attempts.clamp_min(1.0)
        step = self.cfg.angle_step
        widened = (self.max_angle + step).clamp(max=self.cfg.max_angle)
        narrowed = (self.max_angle - step).clamp(min=self.cfg.start_angle)
        self.max_angle = torch.where(decide & (rate >= self.cfg.success_rate), widened, self.max_angle)
        self.max_angle = torch.where(decide & (rate < self.cfg.retreat_rate), narrowed, self.max_angle)
        self._attempts = torch.where(decide, 0.0, self._attempts)
        self._success = torch.where(decide, 0.0, self._success)

    def state_dict(self) -> dict:
        """State for checkpoints (a resumed run continues the same schedule), as plain lists."""
        return {
            "max_angle": self.max_angle.tolist(),
            "attempts": self._attempts.tolist(),
            "success": self._success.tolist(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (also the single-number state of earlier versions, for every partition).

        Raises:
            ValueError: If the state has another number of partitions.
        """
        dev, k = self.max_angle.device, self.num_partitions

        def per_partition(value: object, name: str) -> torch.Tensor:
            t = torch.as_tensor(value, dtype=torch.float32, device=dev).flatten()
            if t.numel() == 1:
                return t.expand(k).clone()
            if t.numel() != k:
                raise ValueError(f"curriculum state has {t.numel()} partitions for '{name}', this environment {k}")
            return t

        self.max_angle = per_partition(state["max_angle"], "max_angle")
        self._attempts = per_partition(state.get("attempts", state.get("done", 0.0)), "attempts")
        self._success = per_partition(state.get("success", 0.0), "success")
