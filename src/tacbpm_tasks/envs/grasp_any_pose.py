"""Grasp-to-AnyPose: an arm-hand picks a tool off a table, lifts it and brings it to sampled goal poses.

The robot is the 22-DoF tactile hand on a 7-DoF arm (29-D actions ``[hand, arm]``; the arm's joints
take target increments, the hand's absolute targets). Each episode places the object lying on the table
at a random position and yaw ("generalized placements"); goals are poses in a workspace above the table,
each next goal a bounded translation from the last ("goal-to-goal translations"), orientations from
``grasp.goal_max_angle`` around the lying pose. Progress is measured on four keypoints of the object
(its origin and three points ``keypoint_offset`` along its axes, scaled with the object): the goal is
reached when the largest object-to-goal keypoint distance falls below ``grasp.goal_tolerance``.

Reward (weights in the config): fingertip approach + lift + keypoint progress + goal bonus − action,
object-velocity and arm–table-contact penalties, after DexPBT's staged arm-hand rewards. In training a
reached goal is replaced by the next one and the episode goes on; in evaluation
(``termination.continue_after_success=False``) it ends the episode, and the Table V errors are the position [cm]
and rotation [deg] errors at that step, a failed episode counting as the caps (20 cm, 20°).

Frames: positions in observations are relative to the table top's centre (world axes) unless stated;
the student state adds the palm pose and the object's keypoints in the palm frame to the in-hand channels.
"""

from __future__ import annotations

import math

import torch

from tacbpm_tasks.assets import tacbpm_arm_hand_constants as arm_consts
from tacbpm_tasks.assets.hand import default_arm_hand
from tacbpm_tasks.assets.objects import object_bounds
from tacbpm_tasks.config import ActionCfg, EnvCfg, GraspCfg, SceneCfg, TableCfg, TerminationCfg, evaluation_setting
from tacbpm_tasks.envs.base import TactileHandEnv
from tacbpm_tasks.mdp.quat import (
    quat_angle,
    quat_canonical,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_rotate,
    quat_rotate_inv,
    random_rotation_so3,
)

GRASP_TEACHER_OBJECTS = ("rubber_hammer",)
"""The teacher family (trained with object scales 0.9 … 1.1, the ``grasp_teacher`` preset)."""
GRASP_HELD_OUT_OBJECTS = ("small_hammer", "blue_brush", "staples_marker", "mallet_hammer")
"""The paper's Table V tools, never seen by the teachers."""

NUM_KEYPOINTS = 4
"""Object origin plus one point along each object axis."""

GRASP_REWARD_WEIGHTS = {
    "fingertip_approach": 20.0,
    "object_lift": 50.0,
    "keypoint_progress": 50.0,
    "goal_reached": 50.0,
    "object_drop": -50.0,
    "object_lin_vel_l2": -0.1,
    "object_ang_vel_l2": -0.01,
    "table_contact": -1.0,
    "action_l2": -0.001,
    "action_rate_l2": -0.005,
}
"""Default (teacher) reward weights; the downstream preset drops ``object_ang_vel_l2`` as in the paper.

The action penalties are a fifth of the in-hand ones: over a 300-step episode the in-hand weights cost
about 22 per episode while holding still (measured on CPU), more than approach and lift can earn.
"""


def make_grasp_env_cfg(
    *,
    objects: tuple[str, ...] = GRASP_TEACHER_OBJECTS,
    num_envs: int = 8,
    device: str = "cpu",
    seed: int = 0,
    play: bool = False,
) -> EnvCfg:
    """Grasp-to-AnyPose config; ``play=True`` is the evaluation setting (one goal per episode)."""
    cfg = EnvCfg(
        task="GraspAnyPose",
        scene=SceneCfg(
            num_envs=num_envs,
            objects=tuple(objects),
            device=device,
            seed=seed,
            robot=default_arm_hand(),
            table=TableCfg(enabled=True),
        ),
        action=ActionCfg(relative_joints=arm_consts.ARM_JOINT_NAMES),
        termination=TerminationCfg(episode_length=300, goal_timeout=0),
        grasp=GraspCfg(),
        reward=dict(GRASP_REWARD_WEIGHTS),
        use_grasp_cache=False,
    )
    return evaluation_setting(cfg) if play else cfg


class GraspAnyPoseEnv(TactileHandEnv):
    """Arm-hand pick-and-place to goal poses, measured on object keypoints."""

    def __init__(self, cfg: EnvCfg) -> None:
        if not cfg.scene.table.enabled:
            raise ValueError("invalid env config: GraspAnyPose needs scene.table.enabled")
        super().__init__(cfg)

    # ------------------------------------------------------------------ set-up (before the first reset)
    def _setup_task(self) -> None:
        """Table frame, lying pose, keypoints (scaled with the randomized objects) and the goal/progress buffers."""
        n, dev, t = self.num_envs, self.device, self.cfg.scene.table
        self.table_origin = torch.tensor((*t.center, t.height), device=dev)
        """Centre of the table top [m], world frame, (3,)."""
        # lying pose: the tools are modelled along their z axis; rotated about x they rest on their side
        self.lying_quat = torch.tensor((math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)), device=dev)
        rest = torch.tensor([-object_bounds(s)[0][1] for s in self.object_specs], device=dev)
        self.rest_height = rest[self.world_object] * self.object_scale
        """Height [m] of the object origin above the table when lying, (N,)."""
        d = self.cfg.grasp.keypoint_offset
        kp = torch.tensor([[0.0, 0.0, 0.0], [d, 0.0, 0.0], [0.0, d, 0.0], [0.0, 0.0, d]], device=dev)
        self.keypoint_local = kp.unsqueeze(0) * self.object_scale[:, None, None]
        """Keypoints [m] in the object frame (scaled with the object), (N, 4, 3)."""
        zeros = lambda *shape: torch.zeros(*shape, device=dev)  # noqa: E731
        self.goal_pos, self.goal_quat = zeros(n, 3), zeros(n, 4)
        """Goal pose: position [m] from the table centre, orientation (x, y, z, w), world frame."""
        self.kp_dist, self.best_kp_dist, self.keypoint_progress = zeros(n), zeros(n), zeros(n)
        self.tip_dist, self.best_tip_dist, self.approach_progress = zeros(n), zeros(n), zeros(n)
        self.lift, self.best_lift, self.lift_progress = zeros(n), zeros(n), zeros(n)
        self.pos_err, self.rot_err = zeros(n), zeros(n)
        self.start_height = zeros(n)
        """Object height [m] above the table top at the episode start, (N,)."""
        self.goals_reached = torch.zeros(n, dtype=torch.long, device=dev)
        """Goals reached in the current episode, (N,)."""

    # ------------------------------------------------------------------ world-frame object state
    def _object_world(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Object position [m] from the table centre and orientation (x, y, z, w), world frame."""
        pose = self.scene.body_q[:, self.obj_body]
        return pose[:, :3] - self.table_origin, pose[:, 3:]

    def object_keypoints(self) -> torch.Tensor:
        """Object keypoints [m] from the table centre, world frame, (N, 4, 3)."""
        pos, quat = self._object_world()
        q = quat.unsqueeze(1).expand(-1, NUM_KEYPOINTS, -1)
        return pos.unsqueeze(1) + quat_rotate(q, self.keypoint_local)

    def goal_keypoints(self) -> torch.Tensor:
        """Goal keypoints [m] from the table centre, world frame, (N, 4, 3)."""
        q = self.goal_quat.unsqueeze(1).expand(-1, NUM_KEYPOINTS, -1)
        return self.goal_pos.unsqueeze(1) + quat_rotate(q, self.keypoint_local)

    # ------------------------------------------------------------------ resets
    def _initial_states(self) -> tuple[torch.Tensor, ...]:
        """Home posture (with noise) and the object lying on the table at a random place and yaw, every world."""
        n, dev, g, gc = self.num_envs, self.device, self.rng, self.cfg.grasp
        q = self.nominal_q.repeat(n, 1)
        q = q + (torch.rand(q.shape, generator=g, device=dev) * 2 - 1) * self.cfg.randomization.reset_joint_noise
        q = torch.maximum(torch.minimum(q, self.upper), self.lower)
        lo, hi = torch.tensor(gc.place_low, device=dev), torch.tensor(gc.place_high, device=dev)
        xy = lo + (hi - lo) * torch.rand(n, 2, generator=g, device=dev)
        pos = self.table_origin + torch.cat((xy, (self.rest_height + 0.003).unsqueeze(-1)), -1)
        yaw = torch.rand(n, generator=g, device=dev) * 2 * math.pi
        z = torch.zeros(n, 3, device=dev)
        z[:, 2] = 1.0
        quat = quat_mul(quat_from_axis_angle(z, yaw), self.lying_quat.expand(n, -1))
        return q, q.clone(), pos, quat

    def _reset_task(self, mask: torch.Tensor) -> None:
        self._sample_goals(mask, first=True)
        self.goals_reached = self.goals_reached.masked_fill(mask, 0)
        pos, _ = self._object_world()
        self.start_height = torch.where(mask, pos[:, 2], self.start_height)
        self._measure()
        self.best_kp_dist = torch.where(mask, self.kp_dist, self.best_kp_dist)
        self.best_tip_dist = torch.where(mask, self.tip_dist, self.best_tip_dist)
        self.best_lift = self.best_lift.masked_fill(mask, 0.0)
        self.success = self.success & ~mask

    def _next_goal(self, mask: torch.Tensor) -> None:
        self.goals_reached = self.goals_reached + (mask & self.success).long()
        self._sample_goals(mask, first=False)
        self._measure()
        self.best_kp_dist = torch.where(mask, self.kp_dist, self.best_kp_dist)

    def _sample_goals(self, mask: torch.Tensor, *, first: bool) -> None:
        """New goal poses for the masked worlds: anywhere in the workspace, or a bounded step from the last goal.

        Orientations: uniform on SO(3) around the lying pose, or SO(3)'s density up to ``grasp.goal_max_angle``.
        """
        n, dev, g, gc = self.num_envs, self.device, self.rng, self.cfg.grasp
        lo, hi = torch.tensor(gc.goal_low, device=dev), torch.tensor(gc.goal_high, device=dev)
        if first:
            pos = lo + (hi - lo) * torch.rand(n, 3, generator=g, device=dev)
        else:
            step = (torch.rand(n, 3, generator=g, device=dev) * 2 - 1) * gc.goal_step
            pos = torch.maximum(torch.minimum(self.goal_pos + step, hi), lo)
        m = mask[:, None]
        self.goal_pos = torch.where(m, pos, self.goal_pos)
        top = torch.full((n,), min(gc.goal_max_angle, math.pi), device=dev)
        delta = random_rotation_so3(torch.zeros_like(top), top, generator=g)
        _, quat = self._object_world()
        goal = quat_mul(delta, quat if first else self.goal_quat)
        self.goal_quat = torch.where(m, goal / goal.norm(dim=-1, keepdim=True), self.goal_quat)

    # ------------------------------------------------------------------ task state
    def _measure(self) -> None:
        """Keypoint, fingertip, lift and pose errors of the current state (no progress bookkeeping)."""
        kp_err = (self.object_keypoints() - self.goal_keypoints()).norm(dim=-1)
        self.kp_dist = kp_err.amax(-1)
        """Largest object-to-goal keypoint distance [m], (N,)."""
        pos, quat = self._object_world()
        tips = self.scene.body_q[:, self.fingertip_body_idx, :3] - self.table_origin
        self.tip_dist = (tips - pos.unsqueeze(1)).norm(dim=-1).mean(-1)
        """Mean fingertip-to-object-origin distance [m], (N,)."""
        self.lift = (pos[:, 2] - self.start_height).clamp(0.0, self.cfg.grasp.lift_height)
        """Object height [m] above its start, capped at ``grasp.lift_height``, (N,)."""
        self.pos_err = (pos - self.goal_pos).norm(dim=-1)
        """Object position error to the goal [m], (N,)."""
        self.rot_err = quat_angle(quat_mul(self.goal_quat, quat_conj(quat)))
        """Object orientation error to the goal [rad], (N,)."""

    def _update_task(self) -> None:
        self._measure()
        self.keypoint_progress = (self.best_kp_dist - self.kp_dist).clamp_min(0.0)
        self.best_kp_dist = torch.minimum(self.best_kp_dist, self.kp_dist)
        self.approach_progress = (self.best_tip_dist - self.tip_dist).clamp_min(0.0)
        self.best_tip_dist = torch.minimum(self.best_tip_dist, self.tip_dist)
        self.lift_progress = (self.lift - self.best_lift).clamp_min(0.0)
        self.best_lift = torch.maximum(self.best_lift, self.lift)
        self.success = self.kp_dist < self.cfg.grasp.goal_tolerance

    def _detect_drops(self) -> torch.Tensor:
        """The object fell off the table (below its top) or left the table's area."""
        pos, _ = self._object_world()
        t = self.cfg.scene.table
        off = (pos[:, 0].abs() > t.half_size[0] + 0.05) | (pos[:, 1].abs() > t.half_size[1] + 0.05)
        return off | (pos[:, 2] < -self.cfg.termination.drop_height)

    # ------------------------------------------------------------------ observations
    def _frame_terms(self) -> dict[str, torch.Tensor]:
        """Proprioception, previous targets, palm pose, object keypoints in the palm frame, tactile."""
        terms = super()._frame_terms()
        palm = torch.cat((self.palm_pos - self.table_origin, quat_canonical(self.palm_quat)), -1)
        q = self.palm_quat.unsqueeze(1).expand(-1, NUM_KEYPOINTS, -1)
        rel = self.object_keypoints() - (self.palm_pos - self.table_origin).unsqueeze(1)
        return {
            "q": terms["q"],
            "u": terms["u"],
            "palm_pose": palm,
            "object_keypoints": quat_rotate_inv(q, rel).flatten(1),
            "tactile_force": terms["tactile_force"],
            "tactile_position": terms["tactile_position"],
        }

    def _task_observation(self) -> torch.Tensor:
        """Goal minus object keypoints [m], world axes, (N, 12)."""
        return (self.goal_keypoints() - self.object_keypoints()).flatten(1)

    def _privileged_observation(self) -> torch.Tensor:
        pos, quat = self._object_world()
        world = torch.cat((pos, quat_canonical(quat), self.goal_pos, quat_canonical(self.goal_quat)), -1)
        return torch.cat((super()._privileged_observation(), world), -1)

    # ------------------------------------------------------------------ extras and logs
    def _task_extras(self) -> dict[str, torch.Tensor]:
        """Table V errors at the end of this step (before a reached goal is replaced), capped at ``grasp.error_cap_*``.

        ``pos_err_cm`` and ``rot_err_deg``, ``rot_err`` [rad] and ``goals_reached`` (before this step's).
        """
        gc = self.cfg.grasp
        return {
            "pos_err_cm": (100.0 * self.pos_err).clamp_max(gc.error_cap_cm),
            "rot_err_deg": torch.rad2deg(self.rot_err).clamp_max(gc.error_cap_deg),
            "rot_err": self.rot_err.clone(),
            "goals_reached": self.goals_reached.clone(),
        }

    def _episode_metrics(self) -> dict[str, torch.Tensor]:
        """Goals per episode, the share of episodes that reached at least one, final keypoint distance and lift."""
        return {
            "goals_reached": (self.goals_reached + self.success.long()).float(),
            "reached_any_goal": ((self.goals_reached > 0) | self.success).float(),
            "final_keypoint_dist": self.kp_dist,
            "final_lift": self.lift,
        }
