"""In-Hand-to-AnyPose: rotate the held object to a goal orientation (success within 0.2 rad)."""

from __future__ import annotations

import torch

from tacbpm_tasks.config import EnvCfg, SceneCfg, evaluation_setting
from tacbpm_tasks.envs.base import IN_HAND_PENALTY_WEIGHTS, TactileHandEnv
from tacbpm_tasks.mdp import observations as obs_terms
from tacbpm_tasks.mdp.curriculum import GoalCurriculum
from tacbpm_tasks.mdp.quat import quat_angle, quat_conj, quat_mul, random_rotation_so3
from tacbpm_tasks.names import MULTI_OBJECTS, SPHERE_TEACHER_OBJECTS, resolve_objects

__all__ = ["MULTI_OBJECTS", "SPHERE_TEACHER_OBJECTS", "InHandAnyPoseEnv", "make_in_hand_env_cfg", "resolve_objects"]

GOAL_MARGIN = 0.1
"""Smallest curriculum goal angle beyond the current success tolerance [rad]."""

IN_HAND_REWARD_WEIGHTS = {
    "object_rot_dist_inv": 0.5,
    "object_rot_progress": 20.0,
    "goal_reached": 50.0,
    **IN_HAND_PENALTY_WEIGHTS,
}
"""Default reward weights (terms documented in ``tacbpm_tasks.mdp.rewards``)."""


def make_in_hand_env_cfg(
    *,
    objects: tuple[str, ...] = ("sphere_0.5",),
    num_envs: int = 8,
    device: str = "cpu",
    seed: int = 0,
    play: bool = False,
) -> EnvCfg:
    """In-Hand-to-AnyPose config.

    Training: goals continue past success within 20 s episodes, 5 s per goal, with the goal-angle
    curriculum. ``play=True`` gives the evaluation setting (:func:`evaluation_setting`: one goal per
    episode on all of SO(3), 0.2 rad, 100 steps).
    """
    cfg = EnvCfg(
        task="InHandAnyPose",
        scene=SceneCfg(num_envs=num_envs, objects=tuple(objects), device=device, seed=seed),
        reward=dict(IN_HAND_REWARD_WEIGHTS),
    )
    return evaluation_setting(cfg) if play else cfg


class InHandAnyPoseEnv(TactileHandEnv):
    """Goal orientations on SO(3) with a goal-angle curriculum per partition; goals continue in training."""

    def _setup_task(self) -> None:
        """Goal buffers and the curriculum (from the base constructor, before the first reset)."""
        n, dev = self.num_envs, self.device
        self.goal_quat = torch.zeros(n, 4, device=dev)
        """Goal orientation (x, y, z, w), palm frame, (N, 4)."""
        self.goal_quat[:, 3] = 1.0
        self.rot_err = torch.zeros(n, device=dev)
        """Orientation error to the goal [rad], (N,)."""
        self.prev_rot_err = torch.zeros(n, device=dev)
        self.goal_angle = torch.zeros(n, device=dev)
        """Orientation error [rad] when the current goal was drawn (its rotation angle), (N,)."""
        per_object = self.cfg.curriculum.per_object
        partition = self.world_object if per_object else torch.zeros_like(self.world_object)
        self.curriculum = GoalCurriculum(
            self.cfg.curriculum,
            self.cfg.termination.success_tolerance,
            partition,
            len(self.object_specs) if per_object else 1,
        )

    def _task_observation(self) -> torch.Tensor:
        return obs_terms.goal_relative_rotation(self)

    def _draw_goals(self, mask: torch.Tensor) -> None:
        """New goals for the masked worlds, relative to the object's current orientation.

        Angles follow SO(3)'s density up to the curriculum's largest angle, at least a little beyond the
        success tolerance while the curriculum runs (no attempt starts solved); uniform on SO(3) without it.
        """
        hi = self.curriculum.world_max_angle()
        if self.cfg.curriculum.enabled:
            lo = torch.minimum(self.curriculum.world_tolerance() + GOAL_MARGIN, hi)
        else:
            lo = torch.zeros_like(hi)
        goal = quat_mul(random_rotation_so3(lo, hi, generator=self.rng), self.object_quat)
        goal = goal / goal.norm(dim=-1, keepdim=True)
        self.goal_quat = torch.where(mask[:, None], goal, self.goal_quat)
        err = self._orientation_error()
        self.rot_err = torch.where(mask, err, self.rot_err)
        self.prev_rot_err = torch.where(mask, err, self.prev_rot_err)
        self.goal_angle = torch.where(mask, err, self.goal_angle)

    def _reset_task(self, mask: torch.Tensor) -> None:
        self._draw_goals(mask)
        self.success = self.success & ~mask

    def _next_goal(self, mask: torch.Tensor) -> None:
        self._draw_goals(mask)

    def _orientation_error(self) -> torch.Tensor:
        return quat_angle(quat_mul(self.goal_quat, quat_conj(self.object_quat)))

    def _update_task(self) -> None:
        self.prev_rot_err = self.rot_err
        self.rot_err = self._orientation_error()
        self.success = self.rot_err < self.curriculum.world_tolerance()

    def _on_attempts(self, attempt_end: torch.Tensor, success: torch.Tensor) -> None:
        self.curriculum.record(attempt_end, success)

    def _task_extras(self) -> dict[str, torch.Tensor]:
        """``rot_err``: orientation error [rad] at the end of this step (the final error of ending episodes)."""
        return {"rot_err": self.rot_err.clone()}

    def _episode_metrics(self) -> dict[str, torch.Tensor]:
        return {"final_rot_err": self.rot_err}

    def _log_state(self) -> dict[str, torch.Tensor]:
        return {
            "Curriculum/max_goal_angle": self.curriculum.world_max_angle(),
            "Curriculum/tolerance": self.curriculum.world_tolerance(),
        }

    def state_dict(self) -> dict:
        """Curriculum state (saved in checkpoints so a resumed run keeps its goal range)."""
        return {"curriculum": self.curriculum.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        if "curriculum" in state:
            self.curriculum.load_state_dict(state["curriculum"])
