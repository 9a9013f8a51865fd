"""The hand's and object's state in the palm frame after a physics step: one Warp kernel per step.

What observations and rewards read — the palm frame, the object's pose and twist and the fingertip poses in it,
the actuated joints' positions, velocities and servo torques — used to be some fifty small torch operations,
twice per step (after the physics and after the resets); on a GPU each is a kernel of its own, queued behind the
physics. :func:`palm_frame_kernel` computes
all of it with one thread per world, and, after the physics, also finds the worlds whose physics blew up
(non-finite values or runaway joint speeds) and cleans their buffers before anything reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

MAX_SANE_VELOCITY = 1.0e3
"""Joint speeds [rad/s or m/s] at or above this count as a physics blow-up, like non-finite values."""

# columns of the kernel's packed output, per world: palm pose, object pose and twist (palm frame), then the
# fingertip positions (3 per pad), their orientations (4 per pad) and four blocks of J joint values
PALM_POS = wp.constant(0)
PALM_QUAT = wp.constant(3)
OBJECT_POS = wp.constant(7)
OBJECT_QUAT = wp.constant(10)
OBJECT_LINVEL = wp.constant(14)
OBJECT_ANGVEL = wp.constant(17)
FINGERTIPS = wp.constant(20)


@wp.func
def _finite_or_zero(x: float) -> float:
    if wp.isfinite(x):
        return x
    return 0.0


@wp.func
def _clean_world(
    i: int,
    max_speed: float,
    joint_q: wp.array2d[float],
    joint_qd: wp.array2d[float],
    body_q: wp.array3d[float],
    body_qd: wp.array3d[float],
    tactile_force: wp.array2d[float],
    tactile_position: wp.array3d[float],
) -> int:
    """Zero world ``i``'s non-finite physics values (and its joint velocities if any); 1 if it blew up."""
    broken = int(0)
    for c in range(joint_q.shape[1]):
        x = joint_q[i, c]
        if not wp.isfinite(x):
            broken = 1
            joint_q[i, c] = 0.0
    for d in range(joint_qd.shape[1]):
        v = joint_qd[i, d]
        if not wp.isfinite(v):
            broken = 1
            joint_qd[i, d] = 0.0
        elif wp.abs(v) >= max_speed:
            broken = 1
    for b in range(body_q.shape[1]):
        for k in range(7):
            x = body_q[i, b, k]
            if not wp.isfinite(x):
                broken = 1
                body_q[i, b, k] = 0.0
        for k in range(6):
            body_qd[i, b, k] = _finite_or_zero(body_qd[i, b, k])
    for p in range(tactile_force.shape[1]):
        f = tactile_force[i, p]
        if not wp.isfinite(f):
            broken = 1
            tactile_force[i, p] = 0.0
        for k in range(3):
            tactile_position[i, p, k] = _finite_or_zero(tactile_position[i, p, k])
    if broken != 0:
        for d in range(joint_qd.shape[1]):
            joint_qd[i, d] = 0.0
    return broken


@wp.func
def _write_poses(
    i: int,
    palm_body: int,
    palm_frame: wp.transform,
    object_body: int,
    fingertip_body: wp.array[wp.int32],
    body_q: wp.array3d[float],
    body_qd: wp.array3d[float],
    out: wp.array2d[float],
):
    """World ``i``'s palm pose, object pose and twist and fingertip poses (palm frame) into ``out``."""
    pb = palm_body
    body = wp.transform(
        wp.vec3(body_q[i, pb, 0], body_q[i, pb, 1], body_q[i, pb, 2]),
        wp.quat(body_q[i, pb, 3], body_q[i, pb, 4], body_q[i, pb, 5], body_q[i, pb, 6]),
    )
    palm = body * palm_frame
    palm_pos = wp.transform_get_translation(palm)
    palm_quat = wp.transform_get_rotation(palm)
    inv = wp.quat_inverse(palm_quat)
    ob = object_body
    obj_pos = wp.quat_rotate(inv, wp.vec3(body_q[i, ob, 0], body_q[i, ob, 1], body_q[i, ob, 2]) - palm_pos)
    obj_quat = inv * wp.quat(body_q[i, ob, 3], body_q[i, ob, 4], body_q[i, ob, 5], body_q[i, ob, 6])
    linvel = wp.quat_rotate(inv, wp.vec3(body_qd[i, ob, 0], body_qd[i, ob, 1], body_qd[i, ob, 2]))
    angvel = wp.quat_rotate(inv, wp.vec3(body_qd[i, ob, 3], body_qd[i, ob, 4], body_qd[i, ob, 5]))
    for k in range(3):
        out[i, PALM_POS + k] = palm_pos[k]
        out[i, OBJECT_POS + k] = obj_pos[k]
        out[i, OBJECT_LINVEL + k] = linvel[k]
        out[i, OBJECT_ANGVEL + k] = angvel[k]
    for k in range(4):
        out[i, PALM_QUAT + k] = palm_quat[k]
        out[i, OBJECT_QUAT + k] = obj_quat[k]
    n_pad = fingertip_body.shape[0]
    col = FINGERTIPS
    for p in range(n_pad):
        tb = fingertip_body[p]
        tip_pos = wp.quat_rotate(inv, wp.vec3(body_q[i, tb, 0], body_q[i, tb, 1], body_q[i, tb, 2]) - palm_pos)
        tip_quat = inv * wp.quat(body_q[i, tb, 3], body_q[i, tb, 4], body_q[i, tb, 5], body_q[i, tb, 6])
        for k in range(3):
            out[i, col + 3 * p + k] = tip_pos[k]
        for k in range(4):
            out[i, col + 3 * n_pad + 4 * p + k] = tip_quat[k]


@wp.func
def _write_joints(
    i: int,
    joint_coord: wp.array[wp.int32],
    joint_dof: wp.array[wp.int32],
    unit_scale: wp.array[float],
    unit_offset: wp.array[float],
    effort_limit: wp.array[float],
    joint_target: wp.array2d[float],
    ke: wp.array2d[float],
    kd: wp.array2d[float],
    joint_q: wp.array2d[float],
    joint_qd: wp.array2d[float],
    col: int,
    out: wp.array2d[float],
):
    """World ``i``'s joint positions, normalized positions, velocities and clamped servo torques from ``col``."""
    n_joint = joint_coord.shape[0]
    for j in range(n_joint):
        q = joint_q[i, joint_coord[j]]
        dof = joint_dof[j]
        qd = joint_qd[i, dof]
        torque = ke[i, dof] * (joint_target[i, j] - q) - kd[i, dof] * qd
        out[i, col + j] = q
        out[i, col + n_joint + j] = unit_scale[j] * q + unit_offset[j]
        out[i, col + 2 * n_joint + j] = qd
        out[i, col + 3 * n_joint + j] = wp.clamp(torque, -effort_limit[j], effort_limit[j])


@wp.kernel(enable_backward=False)
def palm_frame_kernel(
    palm_body: int,
    palm_frame: wp.transform,
    object_body: int,
    fingertip_body: wp.array[wp.int32],
    joint_coord: wp.array[wp.int32],
    joint_dof: wp.array[wp.int32],
    unit_scale: wp.array[float],
    unit_offset: wp.array[float],
    effort_limit: wp.array[float],
    joint_target: wp.array2d[float],
    ke: wp.array2d[float],
    kd: wp.array2d[float],
    detect: int,
    max_speed: float,
    # buffers cleaned in place (with ``detect``)
    joint_q: wp.array2d[float],
    joint_qd: wp.array2d[float],
    body_q: wp.array3d[float],
    body_qd: wp.array3d[float],
    tactile_force: wp.array2d[float],
    tactile_position: wp.array3d[float],
    # outputs
    bad: wp.array[wp.int32],
    out: wp.array2d[float],
):
    """One world per thread: blow-up check and cleaning (with ``detect``), then the palm-frame state.

    Args:
        palm_body: Index of the palm's body within a world.
        palm_frame: The palm frame in that body's frame.
        object_body: Index of the object's body within a world.
        fingertip_body: Index of each fingertip's body within a world, (pads,).
        joint_coord: Coordinate of each actuated joint within a world, (J,).
        joint_dof: DOF of each actuated joint within a world, (J,).
        unit_scale: Per-joint scale of the map to [-1, 1] over the limits, (J,).
        unit_offset: Its offset, (J,).
        effort_limit: Servo torque limit [N·m], (J,).
        joint_target: Servo targets [rad] sent this step, (N, J).
        ke: Servo stiffness of every DOF, (N, dofs per world).
        kd: Servo damping of every DOF, (N, dofs per world).
        detect: 1: check and clean the physics buffers first (after a physics step); 0: read them as they are.
        max_speed: Joint speed above which a world counts as blown up.
        joint_q: Joint coordinates, (N, coords per world).
        joint_qd: Joint velocities, (N, dofs per world).
        body_q: Body poses (x, y, z, qx, qy, qz, qw), world frame, (N, bodies, 7).
        body_qd: Body twists (v_com, ω), world frame, (N, bodies, 6).
        tactile_force: Reported pad forces, (N, pads).
        tactile_position: Reported contact positions, (N, pads, 3).
        bad: 1 where the physics produced non-finite values or a joint speed at or above ``max_speed`` (with
            ``detect``; left alone otherwise), (N,).
        out: The state, (N, 20 + 7 pads + 4 J), in the columns named at the top of this module.
    """
    i = wp.tid()
    if detect != 0:
        bad[i] = _clean_world(i, max_speed, joint_q, joint_qd, body_q, body_qd, tactile_force, tactile_position)
    _write_poses(i, palm_body, palm_frame, object_body, fingertip_body, body_q, body_qd, out)
    col = FINGERTIPS + 7 * fingertip_body.shape[0]
    _write_joints(
        i,
        joint_coord,
        joint_dof,
        unit_scale,
        unit_offset,
        effort_limit,
        joint_target,
        ke,
        kd,
        joint_q,
        joint_qd,
        col,
        out,
    )


@dataclass(frozen=True)
class PalmFrameState:
    """Views into one step's packed output of :func:`palm_frame_kernel` (fresh tensors every call)."""

    palm_pos: torch.Tensor
    """Palm frame origin [m] (the palm surface's centre), world frame, (N, 3)."""
    palm_quat: torch.Tensor
    """Palm frame orientation (x, y, z, w): z out of the palm, x towards the fingers; world frame, (N, 4)."""
    object_pos: torch.Tensor
    """Object position [m], palm frame, (N, 3)."""
    object_quat: torch.Tensor
    """Object orientation (x, y, z, w), palm frame, (N, 4)."""
    object_linvel: torch.Tensor
    """Object centre-of-mass velocity [m/s], palm-frame axes, (N, 3)."""
    object_angvel: torch.Tensor
    """Object angular velocity [rad/s], palm-frame axes, (N, 3)."""
    fingertip_pos: torch.Tensor
    """Fingertip body origins [m], palm frame, (N, pads, 3)."""
    fingertip_quat: torch.Tensor
    """Fingertip body orientations, palm frame, (N, pads, 4)."""
    joint_pos: torch.Tensor
    """Actuated joint positions [rad], (N, J)."""
    joint_pos_norm: torch.Tensor
    """The same mapped to [-1, 1] over the joint limits, (N, J)."""
    joint_vel: torch.Tensor
    """Actuated joint velocities [rad/s], (N, J)."""
    joint_torque: torch.Tensor
    """Servo torques [N·m] of the PD law with its torque limit, (N, J)."""


class PalmFrame:
    """Runs :func:`palm_frame_kernel` over a scene's state buffers (Warp arrays over the scene's torch views).

    Args:
        scene: The :class:`~tacbpm_tasks.sim.scene.Scene` (its state views and model).
        palm_frame: The palm frame in the palm body's frame (x, y, z, qx, qy, qz, qw).
        fingertip_bodies: Fingertip body index per pad, within a world.
        joint_coords: Coordinate of each actuated joint, within a world.
        joint_dofs: DOF of each actuated joint, within a world.
        unit: (scale, offset) per joint of the map to [-1, 1] over the limits.
        effort_limit: Servo torque limit per joint [N·m].
    """

    def __init__(
        self,
        scene: object,
        *,
        palm_frame: torch.Tensor,
        fingertip_bodies: torch.Tensor,
        joint_coords: torch.Tensor,
        joint_dofs: torch.Tensor,
        unit: tuple[torch.Tensor, torch.Tensor],
        effort_limit: torch.Tensor,
    ) -> None:
        self.device = scene.device
        n, layout = scene.layout.num_envs, scene.layout
        self.num_envs, self.num_pads, self.num_joints = n, len(fingertip_bodies), len(joint_coords)
        self.palm_body, self.object_body = scene.hand_layout.palm_body, layout.object_body
        f = [float(x) for x in palm_frame.tolist()]
        self.palm_frame = wp.transform(wp.vec3(*f[:3]), wp.quat(*f[3:]))

        dev = self.device
        self._const_tensors = [
            *(t.to(dev, torch.int32).contiguous() for t in (fingertip_bodies, joint_coords, joint_dofs)),
            *(t.to(dev, torch.float32).contiguous() for t in (unit[0], unit[1], effort_limit)),
        ]
        """The per-pad and per-joint constants, kept alive for the Warp arrays over them."""
        self._consts = [wp.from_torch(t) for t in self._const_tensors]
        dofs = layout.dofs_per_world
        self._ke = scene.model.joint_target_ke.reshape((n, dofs))
        self._kd = scene.model.joint_target_kd.reshape((n, dofs))
        # the kernel cleans these in place: Warp arrays over the very memory of the scene's torch views
        self._buffers = [
            wp.from_torch(scene.joint_q),
            wp.from_torch(scene.joint_qd),
            wp.from_torch(scene.body_q),
            wp.from_torch(scene.body_qd),
            wp.from_torch(scene.tactile_force),
            wp.from_torch(scene.tactile_position),
        ]
        self.width = FINGERTIPS + 7 * self.num_pads + 4 * self.num_joints
        self._bad = torch.zeros(n, dtype=torch.int32, device=self.device)
        self._bad_wp = wp.from_torch(self._bad)

    def __call__(self, joint_target: torch.Tensor, *, detect: bool) -> tuple[PalmFrameState, torch.Tensor | None]:
        """The palm-frame state of every world; with ``detect`` first the blown-up worlds, (N,) bool, cleaned.

        Args:
            joint_target: Servo targets [rad] sent this step, (N, J).
            detect: Check (and clean) the physics buffers first: right after a physics step.
        """
        n, pads, joints = self.num_envs, self.num_pads, self.num_joints
        out = torch.empty(n, self.width, device=self.device)
        target = joint_target.float().contiguous()
        wp.launch(
            palm_frame_kernel,
            dim=n,
            inputs=[
                self.palm_body,
                self.palm_frame,
                self.object_body,
                *self._consts,
                wp.from_torch(target),
                self._ke,
                self._kd,
                int(detect),
                MAX_SANE_VELOCITY,
            ],
            outputs=[*self._buffers, self._bad_wp, wp.from_torch(out)],
            device=self.device,
        )
        tips, joint = FINGERTIPS + 3 * pads, FINGERTIPS + 7 * pads
        state = PalmFrameState(
            palm_pos=out[:, PALM_POS : PALM_POS + 3],
            palm_quat=out[:, PALM_QUAT : PALM_QUAT + 4],
            object_pos=out[:, OBJECT_POS : OBJECT_POS + 3],
            object_quat=out[:, OBJECT_QUAT : OBJECT_QUAT + 4],
            object_linvel=out[:, OBJECT_LINVEL : OBJECT_LINVEL + 3],
            object_angvel=out[:, OBJECT_ANGVEL : OBJECT_ANGVEL + 3],
            fingertip_pos=out[:, FINGERTIPS:tips].view(n, pads, 3),
            fingertip_quat=out[:, tips:joint].view(n, pads, 4),
            joint_pos=out[:, joint : joint + joints],
            joint_pos_norm=out[:, joint + joints : joint + 2 * joints],
            joint_vel=out[:, joint + 2 * joints : joint + 3 * joints],
            joint_torque=out[:, joint + 3 * joints : joint + 4 * joints],
        )
        return state, (self._bad.bool() if detect else None)
