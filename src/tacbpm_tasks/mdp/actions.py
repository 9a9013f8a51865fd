"""The action term: normalized joint targets in [-1, 1] -> smoothed servo targets u [rad]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from tacbpm_tasks.config import ActionCfg


class JointTargetAction:
    """Absolute targets mapped to the joint limits and smoothed by an EMA; relative joints (an arm) integrate.

    NaN entries become 0 (mid-range targets for absolute joints, no motion for relative ones) and ±inf the
    range ends; non-finite entries are counted per world so a policy that starts emitting them is seen.
    """

    def __init__(
        self, cfg: ActionCfg, *, lower: torch.Tensor, upper: torch.Tensor, relative_mask: torch.Tensor
    ) -> None:
        """The action term of one environment.

        Args:
            cfg: Action settings.
            lower: Lower joint limits [rad], (J,).
            upper: Upper joint limits [rad], (J,).
            relative_mask: Joints driven by target increments, (J,) bool.
        """
        self.cfg, self.lower, self.upper, self.relative_mask = cfg, lower, upper, relative_mask
        self.any_relative = bool(relative_mask.any())

    def __call__(
        self, actions: torch.Tensor, joint_target: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One control step's targets.

        Args:
            actions: Policy actions, (N, J); anything outside [-1, 1] is clipped.
            joint_target: Servo targets u [rad] of the last step, (N, J).

        Returns:
            (clean actions in [-1, 1] (N, J), new servo targets u [rad] (N, J), non-finite entries per world (N,)).
        """
        nonfinite = (~torch.isfinite(actions)).sum(-1)
        a = torch.nan_to_num(actions, nan=0.0).clamp(-1.0, 1.0)
        target = self.lower + 0.5 * (a + 1.0) * (self.upper - self.lower)
        alpha = self.cfg.ema
        smoothed = alpha * target + (1.0 - alpha) * joint_target
        if self.any_relative:
            increment = joint_target + a * self.cfg.relative_step
            increment = torch.maximum(torch.minimum(increment, self.upper), self.lower)
            smoothed = torch.where(self.relative_mask, increment, smoothed)
        return a, smoothed, nonfinite
