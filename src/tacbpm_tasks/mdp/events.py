"""Events: start-up randomization, calibration, pushes and fixed-shape initial states of the tactile hand env.

Start-up events run once in the constructor and may read the host; the per-step ones (:func:`apply_pushes`,
:func:`in_hand_initial_states`) draw for every world and never read anything back (the reset blends
their draws into the done worlds only).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import newton
import numpy as np
import torch

from tacbpm_tasks.mdp.grasps import GraspCache
from tacbpm_tasks.mdp.quat import quat_mul, quat_rotate, random_quat

if TYPE_CHECKING:
    from tacbpm_tasks.envs.base import TactileHandEnv

_PER_DOF = ("joint_target_ke", "joint_target_kd", "joint_armature")
_PER_BODY = ("body_mass", "body_inv_mass", "body_inertia", "body_inv_inertia", "body_com")


def model_view(env: TactileHandEnv, name: str) -> torch.Tensor:
    """Torch view of a per-DOF/per-body/per-shape model array, reshaped to (N, per_world, ...)."""
    import warp as wp

    t = wp.to_torch(getattr(env.scene.model, name))
    layout = env.scene.layout
    per_world = (
        layout.dofs_per_world
        if name in _PER_DOF
        else layout.bodies_per_world
        if name in _PER_BODY
        else layout.shapes_per_world
    )
    n = env.num_envs * per_world
    return t[:n].view(env.num_envs, per_world, *t.shape[1:])


def apply_calibration(env: TactileHandEnv) -> None:
    """Servo gains from ``cfg.calibration`` (per joint name), before any randomization scales them.

    Raises:
        ValueError: If the calibration names joints the hand does not have.
    """
    if not env.cfg.calibration:
        return
    from tacbpm_tasks.assets._paths import read_yaml

    servo = (read_yaml(env.cfg.calibration) or {}).get("servo", {})
    unknown = sorted(set(servo) - set(env.hand.joint_names))
    if unknown:
        raise ValueError(f"calibration {env.cfg.calibration}: joints {unknown} are not in the hand")
    ke, kd = model_view(env, "joint_target_ke"), model_view(env, "joint_target_kd")
    for j, name in enumerate(env.hand.joint_names):
        if name in servo:
            ke[:, env.hand_dofs[j]] = float(servo[name]["kp"])
            kd[:, env.hand_dofs[j]] = float(servo[name]["kd"])
    env.scene.notify(int(newton.ModelFlags.JOINT_DOF_PROPERTIES))


def _uniform(env: TactileHandEnv, lo_hi: tuple[float, float], *shape: int) -> torch.Tensor:
    lo, hi = lo_hi
    return lo + (hi - lo) * torch.rand(*shape, generator=env.rng, device=env.device)


def randomize_startup(env: TactileHandEnv) -> None:
    """Per-world physical properties: object scale/mass/friction, servo gains, gravity, pad gains."""
    r, N, flags = env.cfg.randomization, env.num_envs, 0
    trivial = lambda rng: rng[0] == rng[1] == 1.0  # noqa: E731
    shapes = list(env.scene.layout.object_shapes)
    if not trivial(r.object_scale) or not trivial(r.object_mass):
        s = _uniform(env, r.object_scale, N)
        m = _uniform(env, r.object_mass, N)
        env.object_scale = s
        env.object_longest_side = env.object_longest_side * s
        scale, tf = model_view(env, "shape_scale"), model_view(env, "shape_transform")
        radius = model_view(env, "shape_collision_radius")
        scale[:, shapes] *= s[:, None, None]
        tf[:, shapes, :3] *= s[:, None, None]
        radius[:, shapes] *= s[:, None]
        mass_factor = s**3 * m
        env.object_mass = env.object_mass * mass_factor
        b = env.obj_body
        model_view(env, "body_mass")[:, b] *= mass_factor
        model_view(env, "body_inv_mass")[:, b] /= mass_factor
        model_view(env, "body_inertia")[:, b] *= (mass_factor * s**2)[:, None, None]
        model_view(env, "body_inv_inertia")[:, b] /= (mass_factor * s**2)[:, None, None]
        model_view(env, "body_com")[:, b] *= s[:, None]
        flags |= int(newton.ModelFlags.SHAPE_PROPERTIES | newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
    if not trivial(r.object_friction):
        f = _uniform(env, r.object_friction, N)
        env.object_friction = env.object_friction * f
        model_view(env, "shape_material_mu")[:, shapes] *= f[:, None]
        flags |= int(newton.ModelFlags.SHAPE_PROPERTIES)
    if not trivial(r.actuator_gain):
        g = _uniform(env, r.actuator_gain, N, env.num_actions)
        ke, kd = model_view(env, "joint_target_ke"), model_view(env, "joint_target_kd")
        ke[:, env.hand_dofs] *= g
        kd[:, env.hand_dofs] *= g
        flags |= int(newton.ModelFlags.JOINT_DOF_PROPERTIES)
    if r.gravity_magnitude != (9.81, 9.81) or r.gravity_tilt > 0.0:
        mag = _uniform(env, r.gravity_magnitude, N)
        tilt = torch.rand(N, generator=env.rng, device=env.device) * r.gravity_tilt
        phi = torch.rand(N, generator=env.rng, device=env.device) * 2 * math.pi
        grav = torch.stack((tilt.sin() * phi.cos(), tilt.sin() * phi.sin(), -tilt.cos()), -1) * mag[:, None]
        env.scene.model.set_gravity(grav.cpu().numpy().astype(np.float32))
        flags |= int(newton.ModelFlags.MODEL_PROPERTIES)
    env.scene.pad_gains[:] = _uniform(env, env.cfg.tactile.gain_range, N, env.num_pads)
    if flags:
        env.scene.notify(flags)


def apply_pushes(env: TactileHandEnv) -> None:
    """Random velocity kicks on the object, per world with ``randomization.push_probability`` (every step)."""
    r = env.cfg.randomization
    if r.push_probability <= 0.0 or r.push_velocity <= 0.0:
        return
    hit = torch.rand(env.num_envs, generator=env.rng, device=env.device) < r.push_probability
    dv = (torch.rand(env.num_envs, 3, generator=env.rng, device=env.device) * 2 - 1) * r.push_velocity
    env.scene.joint_qd[:, env.obj_dof : env.obj_dof + 3] += dv * hit[:, None]


class GraspTable:
    """The grasp caches of a scene's objects on the device, padded to one table (K objects, G grasps each).

    Sampling picks a grasp per world from its own object's cache without any data-dependent shape.
    """

    def __init__(self, caches: list[GraspCache | None], num_joints: int, device: str) -> None:
        k = len(caches)
        g = max([len(c) for c in caches if c is not None], default=1)
        self.joint_q = torch.zeros(k, g, num_joints, device=device)
        """Joint positions [rad], (K, G, J)."""
        self.joint_target = torch.zeros(k, g, num_joints, device=device)
        """Servo targets [rad], (K, G, J)."""
        self.object_pos = torch.zeros(k, g, 3, device=device)
        """Object position [m], palm frame (unscaled), (K, G, 3)."""
        self.object_quat = torch.zeros(k, g, 4, device=device)
        """Object orientation (x, y, z, w), palm frame, (K, G, 4)."""
        self.count = torch.zeros(k, dtype=torch.long, device=device)
        """Grasps per object (0: no cache), (K,)."""
        for i, c in enumerate(caches):
            if c is None:
                continue
            n = len(c)
            self.joint_q[i, :n] = torch.as_tensor(c.joint_q, device=device)
            self.joint_target[i, :n] = torch.as_tensor(c.joint_target, device=device)
            self.object_pos[i, :n] = torch.as_tensor(c.object_pos, device=device)
            self.object_quat[i, :n] = torch.as_tensor(c.object_quat, device=device)
            self.count[i] = n

    def sample(
        self, world_object: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One random grasp of its object per world: (valid (N,), q (N, J), u (N, J), pos (N, 3), quat (N, 4))."""
        count = self.count[world_object]
        u = torch.rand(world_object.shape[0], generator=generator, device=world_object.device)
        pick = torch.minimum((u * count).long(), (count - 1).clamp_min(0))
        return (
            count > 0,
            self.joint_q[world_object, pick],
            self.joint_target[world_object, pick],
            self.object_pos[world_object, pick],
            self.object_quat[world_object, pick],
        )


def in_hand_initial_states(env: TactileHandEnv) -> tuple[torch.Tensor, ...]:
    """Fresh in-hand start states for every world (the reset blends them into the done worlds).

    A cached stable grasp of the world's object with joint and position noise, or (no cache) the nominal
    posture with the object dropped onto the palm; spheres get a random orientation.

    Returns:
        Hand joints q [rad] (N, J), servo targets u [rad] (N, J), object position [m] and orientation
        (x, y, z, w), world frame, (N, 3) and (N, 4).
    """
    N, dev, g = env.num_envs, env.device, env.rng
    q = env.nominal_q.expand(N, -1)
    pos = torch.zeros(N, 3, device=dev)
    pos[:, 0] = 0.01
    pos[:, 2] = 0.5 * env.object_longest_side + 0.01
    quat = random_quat(N, generator=g, device=dev)
    valid, gq, gu, gpos, gquat = env.grasp_table.sample(env.world_object, g)
    v = valid[:, None]
    u = torch.where(v, gu, q)
    q = torch.where(v, gq, q)
    pos = torch.where(v, gpos * env.object_scale[:, None], pos)
    quat = torch.where(v & ~env.is_sphere[:, None], gquat, quat)  # a sphere's orientation is arbitrary
    r = env.cfg.randomization
    q = q + (torch.rand(q.shape, generator=g, device=dev) * 2 - 1) * r.reset_joint_noise
    q = torch.maximum(torch.minimum(q, env.upper), env.lower)
    pos = pos + (torch.rand(pos.shape, generator=g, device=dev) * 2 - 1) * r.reset_object_noise
    return q, u, env.palm_pos + quat_rotate(env.palm_quat, pos), quat_mul(env.palm_quat, quat)
