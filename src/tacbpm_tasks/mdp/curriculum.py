"""Goal-angle curriculum advanced by the success rate of finished episodes."""

from __future__ import annotations

import math

from tacbpm_tasks.config import CurriculumCfg


class GoalCurriculum:
    """Largest goal angle and success tolerance, widened/tightened as episodes succeed.

    Every method and baseline sees the same schedule: it depends only on the success rate, counted
    over windows of ``cfg.window`` finished episodes.
    """

    def __init__(self, cfg: CurriculumCfg, final_tolerance: float) -> None:
        self.cfg = cfg
        self.final_tolerance = final_tolerance
        self.max_angle = cfg.start_angle if cfg.enabled else math.pi
        """Current largest goal angle [rad]."""
        self._done = 0
        self._success = 0

    @property
    def progress(self) -> float:
        """Fraction of the way from the start angle to the largest angle, in [0, 1]."""
        if not self.cfg.enabled:
            return 1.0
        span = self.cfg.max_angle - self.cfg.start_angle
        return 1.0 if span <= 0 else min(1.0, (self.max_angle - self.cfg.start_angle) / span)

    @property
    def tolerance(self) -> float:
        """Current success tolerance [rad]: start tolerance at the start, the final tolerance at the end."""
        if not self.cfg.enabled:
            return self.final_tolerance
        start = max(self.cfg.start_tolerance, self.final_tolerance)
        return start + (self.final_tolerance - start) * self.progress

    @property
    def uniform(self) -> bool:
        """True once goals are drawn uniformly on SO(3)."""
        return self.max_angle >= math.pi - 1e-6

    def update(self, num_done: int, num_success: int) -> None:
        """Count finished episodes; advance when a full window reached the success rate."""
        if not self.cfg.enabled or num_done == 0:
            return
        self._done += num_done
        self._success += num_success
        if self._done >= self.cfg.window:
            if self._success / self._done >= self.cfg.success_rate:
                self.max_angle = min(self.cfg.max_angle, self.max_angle + self.cfg.angle_step)
            self._done = self._success = 0

    def state_dict(self) -> dict:
        """State for checkpoints (a resumed run continues the same schedule)."""
        return {"max_angle": self.max_angle, "done": self._done, "success": self._success}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        self.max_angle = float(state["max_angle"])
        self._done = int(state["done"])
        self._success = int(state["success"])
