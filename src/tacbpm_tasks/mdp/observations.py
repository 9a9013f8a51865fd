"""Observation terms: pure functions ``f(env) -> Tensor (num_envs, dim)``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from tacbpm_tasks.mdp.quat import quat_canonical, quat_conj, quat_mul

if TYPE_CHECKING:
    from tacbpm_tasks.envs.base import TactileHandEnv


def joint_pos_norm(env: TactileHandEnv) -> torch.Tensor:
    """Joint positions normalized to [-1, 1] over the joint limits (with observation noise), (N, J)."""
    q = env.joint_pos
    if env.cfg.observation.joint_noise > 0.0:
        noise = torch.randn(q.shape, generator=env.rng, device=env.device) * env.cfg.observation.joint_noise
        q = q + noise
    return env.normalize_joint(q)


def joint_target_norm(env: TactileHandEnv) -> torch.Tensor:
    """Servo targets sent during the last step, normalized like the joint positions, (N, J)."""
    return env.normalize_joint(env.joint_target)


def tactile_force(env: TactileHandEnv) -> torch.Tensor:
    """Smoothed pad forces [N], zero without contact, (N, 5)."""
    return env.scene.tactile_force


def tactile_position(env: TactileHandEnv) -> torch.Tensor:
    """Smoothed contact positions [m] in each pad's frame, zero without contact, (N, 15)."""
    return env.scene.tactile_position.flatten(1)


def tactile_taxels(env: TactileHandEnv) -> torch.Tensor:
    """Taxel grids [N] of the current step, flattened pad-major (pads, rows, cols, 3), (N, pads * rows * cols * 3).

    Reshape with ``view(N, pads, rows, cols, 3)`` (sizes in ``env.cfg.tactile.taxels``); only with taxels on.
    """
    return env.tactile_taxels.flatten(1)


def goal_relative_rotation(env: TactileHandEnv) -> torch.Tensor:
    """Rotation from the object to the goal orientation, palm frame, sign-canonical (w >= 0), (N, 4)."""
    return quat_canonical(quat_mul(env.goal_quat, quat_conj(env.object_quat)))


def object_longest_side(env: TactileHandEnv) -> torch.Tensor:
    """Longest side of the object's bounding box [m] (after scale randomization), (N, 1)."""
    return env.object_longest_side.unsqueeze(-1)


def object_state(env: TactileHandEnv) -> torch.Tensor:
    """Object position [m], orientation, linear [m/s] and angular [rad/s] velocity, palm frame, (N, 13)."""
    return torch.cat((env.object_pos, quat_canonical(env.object_quat), env.object_linvel, env.object_angvel), -1)


def object_properties(env: TactileHandEnv) -> torch.Tensor:
    """Object scale factor, friction coefficient and mass [kg], (N, 3)."""
    return torch.stack((env.object_scale, env.object_friction, env.object_mass), -1)


def fingertip_poses(env: TactileHandEnv) -> torch.Tensor:
    """Fingertip positions [m] and orientations, palm frame, (N, 5 * 7)."""
    return torch.cat((env.fingertip_pos.flatten(1), quat_canonical(env.fingertip_quat).flatten(1)), -1)
