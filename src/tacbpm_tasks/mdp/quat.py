"""Quaternion helpers on torch tensors, in Newton's (x, y, z, w) order."""

from __future__ import annotations

import math

import torch

_HAMILTON = torch.zeros(4, 4, 4, dtype=torch.float64, device="cpu")
"""C[i, j, k]: the sign of a_j b_k in component i of a ⊗ b, (x, y, z, w) order."""
for _i, _terms in enumerate(
    (
        ((3, 0, 1), (0, 3, 1), (1, 2, 1), (2, 1, -1)),  # x = aw bx + ax bw + ay bz - az by
        ((3, 1, 1), (0, 2, -1), (1, 3, 1), (2, 0, 1)),  # y = aw by - ax bz + ay bw + az bx
        ((3, 2, 1), (0, 1, 1), (1, 0, -1), (2, 3, 1)),  # z = aw bz + ax by - ay bx + az bw
        ((3, 3, 1), (0, 0, -1), (1, 1, -1), (2, 2, -1)),  # w = aw bw - ax bx - ay by - az bz
    )
):
    for _j, _k, _sign in _terms:
        _HAMILTON[_i, _j, _k] = _sign
_TABLES: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}
_CONJ: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a ⊗ b, shapes (..., 4) (broadcast).

    Three elementwise kernels (the outer product a_j b_k, its product with the sign table, the sum) instead of
    the 28 of the component formula: it runs several times per env step in every world. Exact products with
    ±1 and a four-term sum, so the result equals the component formula to rounding.
    """
    key = (a.device, a.dtype)
    table = _TABLES.get(key)
    if table is None:
        with torch.inference_mode(False):  # a normal tensor even when first asked for in a rollout
            table = _TABLES[key] = _HAMILTON.reshape(4, 16).to(device=a.device, dtype=a.dtype)
    outer = (a.unsqueeze(-1) * b.unsqueeze(-2)).flatten(-2)  # (..., 16): a_j b_k at 4 j + k
    return (outer.unsqueeze(-2) * table).sum(-1)


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate (the inverse of a unit quaternion)."""
    key = (q.device, q.dtype)
    signs = _CONJ.get(key)
    if signs is None:
        with torch.inference_mode(False):  # a normal tensor even when first asked for in a rollout
            signs = _CONJ[key] = torch.tensor([-1.0, -1.0, -1.0, 1.0], device=q.device, dtype=q.dtype)
    return q * signs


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


_SO3_TABLES: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
_SO3_GRID = 4097


def _so3_angle_table(device: torch.device | str) -> tuple[torch.Tensor, torch.Tensor]:
    """Angles θ on [0, π] and the unnormalized SO(3) angle CDF θ − sin θ at them (per device, made once)."""
    key = str(device)
    if key not in _SO3_TABLES:
        theta = torch.linspace(0.0, math.pi, _SO3_GRID, dtype=torch.float64, device="cpu")
        _SO3_TABLES[key] = (theta.float().to(device), (theta - theta.sin()).float().to(device))
    return _SO3_TABLES[key]


def random_rotation_so3(
    min_angle: torch.Tensor, max_angle: torch.Tensor, *, generator: torch.Generator
) -> torch.Tensor:
    """Uniform rotations on SO(3) restricted to angles in [min_angle, max_angle] (per row), shape (n, 4).

    The axis is uniform and the angle has SO(3)'s density (1 − cos θ)/π truncated to the interval, drawn
    by inverting the CDF θ − sin θ on a table (fixed shapes, no host reads). With [0, π] this is the
    uniform distribution on SO(3).

    Args:
        min_angle: Smallest angle [rad] per row, (n,).
        max_angle: Largest angle [rad] per row, (n,), >= ``min_angle``.
        generator: Random stream.
    """
    theta, cdf = _so3_angle_table(min_angle.device)
    lo = min_angle - torch.sin(min_angle)
    hi = max_angle - torch.sin(max_angle)
    n, dev = min_angle.shape[0], min_angle.device
    u = lo + torch.rand(n, generator=generator, device=dev) * (hi - lo)
    idx = torch.searchsorted(cdf, u.contiguous()).clamp(1, _SO3_GRID - 1)
    c0, c1 = cdf[idx - 1], cdf[idx]
    frac = ((u - c0) / (c1 - c0).clamp_min(1e-12)).clamp(0.0, 1.0)
    angle = torch.minimum(torch.maximum(theta[idx - 1] + frac * (theta[idx] - theta[idx - 1]), min_angle), max_angle)
    return quat_from_axis_angle(random_axis(n, generator=generator, device=dev), angle)
