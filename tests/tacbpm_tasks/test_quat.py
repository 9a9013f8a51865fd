import math

import numpy as np
import torch

from tacbpm_tasks.mdp.quat import (
    quat_angle,
    quat_canonical,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_rotate,
    random_quat,
)


def test_rotation_about_z_by_90_degrees():
    q = quat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0]), torch.tensor(math.pi / 2))
    v = quat_rotate(q, torch.tensor([1.0, 0.0, 0.0]))
    assert torch.allclose(v, torch.tensor([0.0, 1.0, 0.0]), atol=1e-6)
    assert torch.allclose(q, torch.tensor([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]))


def test_composition_inverse_and_angle():
    g = torch.Generator().manual_seed(0)
    a, b = random_quat(64, generator=g, device="cpu"), random_quat(64, generator=g, device="cpu")
    v = torch.randn(64, 3, generator=g)
    assert torch.allclose(quat_rotate(quat_mul(a, b), v), quat_rotate(a, quat_rotate(b, v)), atol=1e-5)
    assert torch.allclose(quat_angle(quat_mul(a, quat_conj(a))), torch.zeros(64), atol=1e-3)
    q = quat_from_axis_angle(torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([2.5]))
    assert torch.allclose(quat_angle(q), torch.tensor([2.5]), atol=1e-5)
    assert torch.allclose(quat_angle(-q), torch.tensor([2.5]), atol=1e-5)
    assert (quat_canonical(-q)[..., 3] >= 0).all()


def test_random_quat_is_unit_and_uniformish():
    q = random_quat(20000, generator=torch.Generator().manual_seed(1), device="cpu")
    assert torch.allclose(q.norm(dim=-1), torch.ones(20000), atol=1e-5)
    # Haar measure: the angle t has density (1 - cos t) / pi, so E[cos(t / 2)] = 4 / (3 pi)
    assert abs(q[:, 3].abs().mean().item() - 4 / (3 * math.pi)) < 0.01


def _angles(lo, hi, n=20000, seed=0):
    from tacbpm_tasks.mdp.quat import quat_angle, random_rotation_so3

    g = torch.Generator().manual_seed(seed)
    q = random_rotation_so3(torch.full((n,), lo), torch.full((n,), hi), generator=g)
    assert torch.allclose(q.norm(dim=-1), torch.ones(n), atol=1e-5)
    return quat_angle(q).double().numpy()


def test_goal_angles_follow_the_so3_density():
    """KS test against SO(3)'s angle CDF (θ − sin θ)/π, whole range and truncated; a uniform angle fails it."""
    from scipy.stats import kstest

    def cdf(lo, hi):
        f = lambda t: t - np.sin(t)  # noqa: E731
        return lambda t: (f(np.clip(t, lo, hi)) - f(lo)) / (f(hi) - f(lo))

    assert kstest(_angles(0.0, math.pi), cdf(0.0, math.pi)).pvalue > 0.01
    assert kstest(_angles(0.5, 2.0, seed=1), cdf(0.5, 2.0)).pvalue > 0.01
    uniform = np.random.default_rng(0).uniform(0.0, math.pi, 20000)  # the old sampler's angles
    assert kstest(uniform, cdf(0.0, math.pi)).pvalue < 1e-6
    a = _angles(0.3, 0.31, n=100, seed=2)
    assert ((a >= 0.3 - 1e-5) & (a <= 0.31 + 1e-5)).all()


def test_quat_mul_is_the_hamilton_product_in_any_shape():
    """The table form against the component formula (float64), with broadcasting and expanded inputs."""
    g = torch.Generator().manual_seed(3)
    a, b = (
        torch.randn(7, 5, 4, generator=g, dtype=torch.float64),
        torch.randn(7, 5, 4, generator=g, dtype=torch.float64),
    )
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    want = torch.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        dim=-1,
    )
    assert torch.allclose(quat_mul(a, b), want, atol=1e-12)
    assert torch.allclose(quat_mul(a.float(), b.float()), want.float(), atol=1e-5)
    assert torch.allclose(quat_mul(a[0, 0], b), quat_mul(a[0, 0].expand(7, 5, 4), b), atol=1e-12)
    assert quat_mul(a[0, 0], b[0, 0]).shape == (4,)


def test_first_use_in_inference_mode_leaves_autograd_working():
    """The cached sign tables are made outside inference mode, whatever mode the first call ran in."""
    from tacbpm_tasks.mdp import quat

    quat._TABLES.clear()
    quat._CONJ.clear()
    with torch.inference_mode():
        quat_mul(torch.rand(2, 4), torch.rand(2, 4))
        quat_conj(torch.rand(2, 4))
    a = torch.rand(3, 4, requires_grad=True)
    quat_mul(a, quat_conj(a)).sum().backward()
    assert a.grad is not None and torch.isfinite(a.grad).all()
