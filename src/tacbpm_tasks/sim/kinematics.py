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


@wp.struct
class BodyMap:
    """Where the palm, the object and the fingertips sit among a world's bodies."""

    palm_body: int
    """Index of the palm's body within a world."""
    palm_frame: wp.transform
    """The palm frame in that body's frame."""
    object_body: int
    """Index of the object's body within a world."""
    fingertip_body: wp.array[wp.int32]
    """Index of each fingertip's body within a world, (pads,)."""


@wp.struct
class JointMap:
    """The actuated joints within a world and their servos."""

    coord: wp.array[wp.int32]
    """Coordinate of each actuated joint within a world, (J,)."""
    unit_scale: wp.array[float]
    """Per-joint scale of the map of that coordinate to [-1, 1] over the limits, (J,)."""
    unit_offset: wp.array[float]
    """Its offset, (J,)."""
    effort_limit: wp.array[float]
    """Servo torque limit [N·m], (J,)."""
    ke: wp.array2d[float]
    """Servo stiffness of every DOF, (N, dofs per world)."""
    kd: wp.array2d[float]
    """Servo damping of every DOF, (N, dofs per world)."""
    dof: wp.array[wp.int32]
    """DOF of each actuated joint within a world: its column of ``ke``, ``kd`` and the joint velocities, (J,)."""


@wp.struct
class PhysicsBuffers:
    """The scene's state and pad readings: read, and after a physics step cleaned in place (world-major)."""

    joint_q: wp.array2d[float]
    """Joint coordinates, (N, coords per world)."""
    body_q: wp.array2d[wp.transform]
    """Body poses, world frame, (N, bodies)."""
    joint_qd: wp.array2d[float]
    """Joint velocities, (N, dofs per world)."""
    body_qd: wp.array2d[wp.spatial_vector]
    """Body twists (v_com, ω), world frame, (N, bodies)."""
    tactile_position: wp.array2d[wp.vec3]
    """Reported contact positions [m], (N, pads)."""
    tactile_force: wp.array2d[float]
    """Reported pad forces [N], (N, pads)."""


@wp.func
def _finite_or_zero(x: float) -> float:
    """``x``, or 0 where it is not finite.

    Args:
        x: The value.
    """
    if wp.isfinite(x):
        return x
    return 0.0


@wp.func
def _clean_world(i: int, max_speed: float, buf: PhysicsBuffers) -> int:
    """Zero world ``i``'s non-finite physics values (and its joint velocities if any); 1 if it blew up.

    Args:
        i: The world.
        max_speed: Joint speed at or above which the world counts as blown up.
        buf: The buffers to check and clean.
    """
    broken = int(0)
    for c in range(buf.joint_q.shape[1]):
        x = buf.joint_q[i, c]
        if not wp.isfinite(x):
            broken = 1
            buf.joint_q[i, c] = 0.0
    for d in range(buf.joint_qd.shape[1]):
        v = buf.joint_qd[i, d]
        if not wp.isfinite(v):
            broken = 1
            buf.joint_qd[i, d] = 0.0
        elif wp.abs(v) >= max_speed:
            broken = 1
    for b in range(buf.body_q.shape[1]):
        X = buf.body_q[i, b]
        for k in range(7):
            if not wp.isfinite(X[k]):
                broken = 1
                X[k] = 0.0
        buf.body_q[i, b] = X
        twist = buf.body_qd[i, b]
        for k in range(6):
            twist[k] = _finite_or_zero(twist[k])
        buf.body_qd[i, b] = twist
    for p in range(buf.tactile_force.shape[1]):
        f = buf.tactile_force[i, p]
        if not wp.isfinite(f):
            broken = 1
            buf.tactile_force[i, p] = 0.0
        point = buf.tactile_position[i, p]
        for k in range(3):
            point[k] = _finite_or_zero(point[k])
        buf.tactile_position[i, p] = point
    if broken != 0:
        for d in range(buf.joint_qd.shape[1]):
            buf.joint_qd[i, d] = 0.0
    return broken


@wp.func
def _write_poses(i: int, bodies: BodyMap, buf: PhysicsBuffers, out: wp.array2d[float]):
    """World ``i``'s palm pose, object pose and twist and fingertip poses (palm frame) into ``out``.

    Args:
        i: The world.
        bodies: The palm's, object's and fingertips' bodies.
        buf: The body poses and twists.
        out: The packed state (columns up to the joints').
    """
    palm = buf.body_q[i, bodies.palm_body] * bodies.palm_frame
    palm_pos = wp.transform_get_translation(palm)
    palm_quat = wp.transform_get_rotation(palm)
    inv = wp.quat_inverse(palm_quat)
    obj = buf.body_q[i, bodies.object_body]
    twist = buf.body_qd[i, bodies.object_body]
    obj_pos = wp.quat_rotate(inv, wp.transform_get_translation(obj) - palm_pos)
    obj_quat = inv * wp.transform_get_rotation(obj)
    linvel = wp.quat_rotate(inv, wp.spatial_top(twist))
    angvel = wp.quat_rotate(inv, wp.spatial_bottom(twist))
    for k in range(3):
        out[i, PALM_POS + k] = palm_pos[k]
        out[i, OBJECT_POS + k] = obj_pos[k]
        out[i, OBJECT_LINVEL + k] = linvel[k]
        out[i, OBJECT_ANGVEL + k] = angvel[k]
    for k in range(4):
        out[i, PALM_QUAT + k] = palm_quat[k]
        out[i, OBJECT_QUAT + k] = obj_quat[k]
    n_pad = bodies.fingertip_body.shape[0]
    col = FINGERTIPS
    for p in range(n_pad):
        tip = buf.body_q[i, bodies.fingertip_body[p]]
        tip_pos = wp.quat_rotate(inv, wp.transform_get_translation(tip) - palm_pos)
        tip_quat = inv * wp.transform_get_rotation(tip)
        for k in range(3):
            out[i, col + 3 * p + k] = tip_pos[k]
        for k in range(4):
            out[i, col + 3 * n_pad + 4 * p + k] = tip_quat[k]


@wp.func
def _write_joints(
    i: int, joints: JointMap, joint_target: wp.array2d[float], buf: PhysicsBuffers, col: int, out: wp.array2d[float]
):
    """World ``i``'s joint positions, normalized positions, velocities and clamped servo torques from ``col``.

    Args:
        i: The world.
        joints: The actuated joints and their servos.
        joint_target: Servo targets [rad] sent this step, (N, J).
        buf: The joint coordinates and velocities.
        col: The first joint column of ``out``.
        out: The packed state.
    """
    n_joint = joints.coord.shape[0]
    for j in range(n_joint):
        q = buf.joint_q[i, joints.coord[j]]
        dof = joints.dof[j]
        qd = buf.joint_qd[i, dof]
        torque = joints.ke[i, dof] * (joint_target[i, j] - q) - joints.kd[i, dof] * qd
        out[i, col + j] = q
        out[i, col + n_joint + j] = joints.unit_scale[j] * q + joints.unit_offset[j]
        out[i, col + 2 * n_joint + j] = qd
        out[i, col + 3 * n_joint + j] = wp.clamp(torque, -joints.effort_limit[j], joints.effort_limit[j])


@wp.kernel(enable_backward=False)
def palm_frame_kernel(
    bodies: BodyMap,
    joints: JointMap,
    joint_target: wp.array2d[float],
    detect: int,
    max_speed: float,
    # buffers cleaned in place (with ``detect``)
    buf: PhysicsBuffers,
    # outputs
    bad: wp.array[wp.int32],
    out: wp.array2d[float],
):
    """One world per thread: blow-up check and cleaning (with ``detect``), then the palm-frame state.

    Args:
        bodies: The palm's, object's and fingertips' bodies within a world.
        joints: The actuated joints within a world and their servos.
        joint_target: Servo targets [rad] sent this step, (N, J).
        detect: 1: check and clean the physics buffers first (after a physics step); 0: read them as they are.
        max_speed: Joint speed above which a world counts as blown up.
        buf: The scene's joint and body state and reported pad readings.
        bad: 1 where the physics produced non-finite values or a joint speed at or above ``max_speed`` (with
            ``detect``; left alone otherwise), (N,).
        out: The state, (N, 20 + 7 pads + 4 J), in the columns named at the top of this module.
    """
    i = wp.tid()
    if detect != 0:
        bad[i] = _clean_world(i, max_speed, buf)
    _write_poses(i, bodies, buf, out)
    _write_joints(i, joints, joint_target, buf, FINGERTIPS + 7 * bodies.fingertip_body.shape[0], out)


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


def _device_array(t: torch.Tensor, dtype: torch.dtype, device: str) -> wp.array:
    """A Warp array over a contiguous copy of ``t`` as ``dtype`` on ``device`` (it keeps that copy alive)."""
    return wp.from_torch(t.to(device, dtype).contiguous())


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
        dev, dofs = self.device, layout.dofs_per_world
        f = [float(x) for x in palm_frame.tolist()]
        # the structs hold their Warp arrays, and each array the torch tensor under it
        self._bodies = BodyMap()
        self._bodies.palm_body = scene.hand_layout.palm_body
        self._bodies.palm_frame = wp.transform(wp.vec3(*f[:3]), wp.quat(*f[3:]))
        self._bodies.object_body = layout.object_body
        self._bodies.fingertip_body = _device_array(fingertip_bodies, torch.int32, dev)
        self._joints = JointMap()
        self._joints.coord = _device_array(joint_coords, torch.int32, dev)
        self._joints.unit_scale = _device_array(unit[0], torch.float32, dev)
        self._joints.unit_offset = _device_array(unit[1], torch.float32, dev)
        self._joints.effort_limit = _device_array(effort_limit, torch.float32, dev)
        self._joints.ke = scene.model.joint_target_ke.reshape((n, dofs))
        self._joints.kd = scene.model.joint_target_kd.reshape((n, dofs))
        self._joints.dof = _device_array(joint_dofs, torch.int32, dev)
        # the kernel cleans these in place: Warp arrays over the very memory of the scene's torch views
        self._buffers = PhysicsBuffers()
        self._buffers.joint_q = wp.from_torch(scene.joint_q)
        self._buffers.body_q = wp.from_torch(scene.body_q, dtype=wp.transform)
        self._buffers.joint_qd = wp.from_torch(scene.joint_qd)
        self._buffers.body_qd = wp.from_torch(scene.body_qd, dtype=wp.spatial_vector)
        self._buffers.tactile_position = wp.from_torch(scene.tactile_position, dtype=wp.vec3)
        self._buffers.tactile_force = wp.from_torch(scene.tactile_force)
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
            inputs=[self._bodies, self._joints, wp.from_torch(target), int(detect), MAX_SANE_VELOCITY],
            outputs=[self._buffers, self._bad_wp, wp.from_torch(out)],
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
