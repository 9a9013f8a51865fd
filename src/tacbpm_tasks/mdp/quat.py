"""Quaternion helpers on torch tensors, in Newton's (x, y, z, w) order."""

from __future__ import annotations

import math

import torch


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a ⊗ b, shapes (..., 4)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        dim=-1,
    )


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate (the inverse of a unit quaternion)."""
    return torch.cat((-q[..., :3], q[..., 3:]), dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_rotate_inv(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors by the inverse of q."""
    return quat_rotate(quat_conj(q), v)


def quat_canonical(q: torch.Tensor) -> torch.Tensor:
    """Sign-canonical form with w >= 0 (q and -q are the same rotation)."""
    return torch.where(q[..., 3:] < 0.0, -q, q)


def quat_angle(q: torch.Tensor) -> torch.Tensor:
    """Rotation angle [rad] in [0, pi] of unit quaternions."""
    return 2.0 * torch.atan2(q[..., :3].norm(dim=-1), q[..., 3].abs())


def quat_from_axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Quaternion of a rotation by ``angle`` (...,) about unit ``axis`` (..., 3)."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat((axis * torch.sin(half), torch.cos(half)), dim=-1)


def random_quat(n: int, *, generator: torch.Generator, device: str | torch.device) -> torch.Tensor:
    """Uniform random rotations on SO(3) (Shoemake's method), shape (n, 4)."""
    u = torch.rand(n, 3, generator=generator, device=device)
    r1, r2 = torch.sqrt(1.0 - u[:, 0]), torch.sqrt(u[:, 0])
    t1, t2 = 2.0 * math.pi * u[:, 1], 2.0 * math.pi * u[:, 2]
    return torch.stack((r1 * torch.sin(t1), r1 * torch.cos(t1), r2 * torch.sin(t2), r2 * torch.cos(t2)), dim=-1)


def random_axis(n: int, *, generator: torch.Generator, device: str | torch.device) -> torch.Tensor:
    """Uniform random unit vectors, shape (n, 3)."""
    v = torch.randn(n, 3, generator=generator, device=device)
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def random_rotation_within(
    min_angle: float, max_angle: float, n: int, *, generator: torch.Generator, device: str | torch.device
) -> torch.Tensor:
    """Rotations with a uniform random axis and an angle uniform in [min_angle, max_angle], shape (n, 4)."""
    angle = min_angle + torch.rand(n, generator=generator, device=device) * (max_angle - min_angle)
    return quat_from_axis_angle(random_axis(n, generator=generator, device=device), angle)
