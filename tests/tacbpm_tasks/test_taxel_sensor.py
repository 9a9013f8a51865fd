"""The taxel grids' sensor model (``TaxelCfg``'s faults, ``taxel_sensor_kernel``): dead taxels read zero, crosstalk
keeps each pad's sum, saturation and quantization bound and step the readings, and the lag rises and falls with
its two time constants."""

import math

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.config import TaxelCfg

STEPS = 6


def make(num_envs=2, **faults):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=num_envs, device="cpu", seed=5)
    cfg.tactile.taxels = TaxelCfg(**faults)
    return tacbpm_tasks.make_from_cfg(cfg)


def rollout(env):
    g = torch.Generator().manual_seed(1)
    grids = []
    for _ in range(STEPS):
        env.step(0.3 * (2 * torch.rand(env.num_envs, env.num_actions, generator=g) - 1))
        grids.append(env.snapshot()["taxels"].clone())  # what the viewer, the video and a recording draw
    return grids


@pytest.fixture(scope="module")
def plain():
    return rollout(make())


def test_dead_taxels_read_zero_and_a_reset_draws_the_worlds_mask_again(plain):
    env = make(num_envs=4, dead_fraction=0.3)
    alive = torch.as_tensor(env.scene.taxel_alive.numpy()).view(4, 5, -1).clone()  # numpy() shares the memory
    assert 0.25 < 1 - alive.mean() < 0.35
    grids = rollout(env)
    dead = (alive == 0).view(4, 5, env.cfg.tactile.taxels.rows, env.cfg.tactile.taxels.cols)
    assert all(g[dead].abs().max() == 0 for g in grids)
    assert max(g[~dead].abs().max() for g in grids) > 0  # the living ones feel the object
    env.reset_worlds(torch.tensor([True, False, False, False]))
    again = torch.as_tensor(env.scene.taxel_alive.numpy()).view(4, 5, -1)
    assert not torch.equal(again[0], alive[0]) and torch.equal(again[1:], alive[1:])


def test_crosstalk_spreads_each_grid_and_keeps_its_sums_within_one_percent(plain):
    grids = rollout(make(crosstalk=0.15))
    touched = 0
    for leaked, clean in zip(grids, plain, strict=True):
        sums, want = leaked.sum((2, 3)), clean.sum((2, 3))  # (N, pads, 3)
        pressed = want[..., 0] > 1e-3
        touched += int(pressed.sum())
        assert torch.allclose(sums[pressed], want[pressed], rtol=0.01, atol=1e-6)
        if pressed.any():
            assert not torch.equal(leaked, clean)
    assert touched > 0


def test_saturation_caps_and_quantization_steps_every_channel(plain):
    top, step = 0.02, 0.005
    grids = rollout(make(saturation=top, resolution=step))
    g = torch.stack(grids)
    assert g[..., 0].min() >= 0 and g[..., 0].max() <= top + 1e-7 and g[..., 1:].abs().max() <= top + 1e-7
    assert torch.allclose(g / step, torch.round(g / step), atol=1e-4)
    assert (g[..., 0] >= top - 1e-7).any()  # the contact's peak pressed past the range
    assert torch.stack(plain)[..., 0].max() > top


def test_a_step_load_rises_and_falls_with_the_two_time_constants():
    env = make(num_envs=1, rise_steps=2.0, fall_steps=6.0)
    sc = env.scene
    sc.taxel_lag.zero_()
    rise, fall = 1 - math.exp(-1 / 2), 1 - math.exp(-1 / 6)
    sc.tactile_force.fill_(1.0)  # the pads report contact: the grid is not dead-banded
    readings = []
    for t in range(12):
        sc.tactile_taxels.zero_()
        if t < 6:
            sc.tactile_taxels[..., 0] = 1.0  # 1 N on every taxel, then none
        sc.taxel_sensor()
        readings.append(float(sc.tactile_taxels[0, 0, 4, 3, 0]))
    up = [1 - (1 - rise) ** (t + 1) for t in range(6)]
    down = [up[-1] * (1 - fall) ** (t + 1) for t in range(6)]
    assert readings == pytest.approx(up + down, abs=1e-5)
    assert readings[6] > 0.5 * readings[5]  # unloading is slower than loading


def test_the_faults_are_off_by_default_and_checked():
    assert not TaxelCfg().sensor_faults
    for field, bad in (("dead_fraction", 1.0), ("crosstalk", 0.3), ("saturation", -1.0), ("fall_steps", -1.0)):
        with pytest.raises(ValueError, match=f"tactile.taxels.{field.split('_')[0]}"):
            TaxelCfg(**{field: bad}).validate()


def test_every_fault_at_once_runs_and_what_the_panels_draw_is_what_the_policy_reads():
    env = make(dead_fraction=0.2, crosstalk=0.1, rise_steps=1.0, fall_steps=3.0, saturation=0.5, resolution=0.01)
    grids = rollout(env)
    assert all(torch.isfinite(g).all() for g in grids) and grids[-1].abs().sum() > 0
    obs = env.get_observations()["student_taxels"]
    assert torch.equal(obs, env.snapshot()["taxels"].flatten(1))  # the viewer's and the video's panels draw these
    dead = torch.as_tensor(env.scene.taxel_alive.numpy()).view_as(obs[..., ::3]) == 0
    assert obs[..., ::3][dead].abs().max() == 0
