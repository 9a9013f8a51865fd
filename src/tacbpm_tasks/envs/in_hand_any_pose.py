"""In-Hand-to-AnyPose: rotate the held object to a goal orientation (success within 0.2 rad)."""

from __future__ import annotations

import torch

from tacbpm_tasks.config import EnvCfg, SceneCfg
from tacbpm_tasks.envs.base import TactileHandEnv
from tacbpm_tasks.mdp import observations as obs_terms
from tacbpm_tasks.mdp.curriculum import GoalCurriculum
from tacbpm_tasks.mdp.quat import quat_angle, quat_conj, quat_mul, random_quat, random_rotation_within

SPHERE_TEACHER_OBJECTS = tuple(f"sphere_{s / 10:.1f}" for s in range(3, 11))
"""The eight sphere specialists' objects, scales 0.3 … 1.0."""
MULTI_OBJECTS = ("block_03", "block_05", "bottle_01", "fruit_02", "trash_can_02")
"""The paper's Multi setting: one policy on five objects at once."""

GOAL_MARGIN = 0.1
"""Smallest curriculum goal angle beyond the current success tolerance [rad]."""

IN_HAND_REWARD_WEIGHTS = {
    "object_rot_dist_inv": 0.5,
    "object_rot_progress": 20.0,
    "goal_reached": 50.0,
    "object_pos_drift": -10.0,
    "action_l2": -0.005,
    "action_rate_l2": -0.02,
    "posture_l2": -0.005,
    "torque_l2": -0.05,
    "work": -0.05,
    "object_drop": -50.0,
}
"""Default reward weights (terms documented in ``tacbpm_tasks.mdp.rewards``)."""


def resolve_objects(obj: str) -> tuple[str, ...]:
    """Expand an object option: a catalog name, a comma list, ``multi`` or ``spheres`` (the teachers)."""
    if obj == "multi":
        return MULTI_OBJECTS
    if obj == "spheres":
        return SPHERE_TEACHER_OBJECTS
    return tuple(o.strip() for o in obj.split(",") if o.strip())


def make_in_hand_env_cfg(
    *,
    objects: tuple[str, ...] = ("sphere_0.5",),
    num_envs: int = 8,
    device: str = "cpu",
    seed: int = 0,
    play: bool = False,
) -> EnvCfg:
    """In-Hand-to-AnyPose config; ``play=True`` gives the evaluation setting (full SO(3), 0.2 rad, no curriculum)."""
    cfg = EnvCfg(
        task="InHandAnyPose",
        scene=SceneCfg(num_envs=num_envs, objects=tuple(objects), device=device, seed=seed),
        reward=dict(IN_HAND_REWARD_WEIGHTS),
    )
    if play:
        cfg.curriculum.enabled = False
    return cfg


class InHandAnyPoseEnv(TactileHandEnv):
    """Goal orientations sampled on SO(3) (with a goal-angle curriculum); success ends the episode."""

    def __init__(self, cfg: EnvCfg) -> None:
        self.curriculum = GoalCurriculum(cfg.curriculum, cfg.termination.success_tolerance)
        self.goal_quat: torch.Tensor | None = None
        """Goal orientation (x, y, z, w), palm frame, (N, 4)."""
        super().__init__(cfg)

    def _task_observation(self) -> torch.Tensor:
        return obs_terms.goal_relative_rotation(self)

    def _reset_task(self, mask: torch.Tensor) -> None:
        ids = mask.nonzero().squeeze(-1)
        n = len(ids)
        if self.goal_quat is None:  # first reset, from the base constructor
            self.goal_quat = torch.zeros(self.num_envs, 4, device=self.device)
            self.goal_quat[:, 3] = 1.0
            self.rot_err = torch.zeros(self.num_envs, device=self.device)
            self.prev_rot_err = torch.zeros(self.num_envs, device=self.device)
        if self.curriculum.uniform:
            goal = random_quat(n, generator=self.rng, device=self.device)
        else:
            # at least a little beyond the tolerance, so no episode starts already solved
            lo = min(self.curriculum.tolerance + GOAL_MARGIN, self.curriculum.max_angle)
            delta = random_rotation_within(lo, self.curriculum.max_angle, n, generator=self.rng, device=self.device)
            goal = quat_mul(delta, self.object_quat[ids])
        self.goal_quat[ids] = goal / goal.norm(dim=-1, keepdim=True)
        self.rot_err[ids] = self._orientation_error()[ids]
        self.prev_rot_err[ids] = self.rot_err[ids]
        self.success[ids] = False

    def _orientation_error(self) -> torch.Tensor:
        return quat_angle(quat_mul(self.goal_quat, quat_conj(self.object_quat)))

    def _update_task(self) -> None:
        self.prev_rot_err = self.rot_err
        self.rot_err = self._orientation_error()
        """Orientation error to the goal [rad], (N,)."""
        self.success = self.rot_err < self.curriculum.tolerance

    def _task_extras(self) -> dict[str, torch.Tensor]:
        """``rot_err``: orientation error [rad] at the end of this step (the final error of ending episodes)."""
        return {"rot_err": self.rot_err.clone()}

    def _task_log(self, done: torch.Tensor) -> dict[str, float]:
        self.curriculum.update(int(done.sum()), int((self.success & done).sum()))
        return {
            "Curriculum/max_goal_angle": torch.tensor(self.curriculum.max_angle),
            "Curriculum/tolerance": torch.tensor(self.curriculum.tolerance),
            "Metrics/final_rot_err": self.rot_err[done].mean(),
        }

    def state_dict(self) -> dict:
        """Curriculum state (saved in checkpoints so a resumed run keeps its goal range)."""
        return {"curriculum": self.curriculum.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        if "curriculum" in state:
            self.curriculum.load_state_dict(state["curriculum"])
