"""A run's training budget, and whether a run has spent it: one type for the CLIs, the loop and the pipeline."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Budget:
    """How far a run trains: ``max_iterations`` in total, and optionally env steps and wall time (0: no limit)."""

    max_iterations: int
    max_env_steps: int = 0
    max_wall_time: float = 0.0
    """Seconds of this process's training (a resume starts its own clock)."""

    @classmethod
    def of(cls, cfg: Any) -> Budget:
        """The budget of an ``AgentCfg`` or ``DistillCfg``, or of their saved ``agent`` / ``distill`` mapping."""
        get = cfg.get if isinstance(cfg, dict) else lambda key, default=None: getattr(cfg, key, default)
        return cls(
            max_iterations=int(get("max_iterations")),
            max_env_steps=int(get("max_env_steps", 0) or 0),
            max_wall_time=float(get("max_wall_time", 0.0) or 0.0),
        )

    def reached(self, *, iterations: int, env_steps: int) -> str:
        """Why a run at ``iterations`` and ``env_steps`` has nothing left (``3 of 3 iterations``), or ``""``."""
        if iterations >= self.max_iterations:
            return f"{iterations} of {self.max_iterations} iterations"
        if self.max_env_steps and env_steps >= self.max_env_steps:
            return f"{env_steps} of {self.max_env_steps} env steps"
        return ""

    def stop_early(self, *, env_steps: int, wall_start: float) -> bool:
        """Whether the env steps or the wall time (since ``wall_start``) end training before its iterations do."""
        if self.max_env_steps and env_steps >= self.max_env_steps:
            return True
        return bool(self.max_wall_time) and time.time() - wall_start > self.max_wall_time
