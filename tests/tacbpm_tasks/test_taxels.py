"""Taxel grids: synthetic contacts against hand-computed maps, and real contacts through the env step.

Tolerances: a grid's normal forces sum to its pad's net normal force to 1e-4 relative (float32 sums of 70
weights; measured 6e-7), the reported grid of a mesh fingertip to 5e-3 (its negative pressures clipped: measured
1.7e-3 over 20 steps of robots/leap16_hand); symmetric maps agree with their mirror image to 1e-5 of the peak
(synthetic) or 1e-3 (physics); the centroid of a map lies within 0.1 mm (synthetic) or 0.2 mm (physics) of the
contact point.
"""

import dataclasses
import math

import numpy as np
import pytest
import torch
import warp as wp

import tacbpm_tasks
from tacbpm_tasks.config import TaxelCfg
from tacbpm_tasks.sim.taxels import (
    TaxelContacts,
    TaxelGrid,
    taxel_clear_kernel,
    taxel_finish_kernel,
    taxel_splat_kernel,
)
from tacbpm_tasks.testing import forbid_host_reads

BOX_HAND = tacbpm_tasks.HandSpec(  # tests/tacbpm_tasks/test_tactile_physics.py's flat box pads; pad 0 yawed 0.5 rad
    path=str(__import__("pathlib").Path(__file__).parent / "data" / "box_pad_hand.xml"),
    joint_names=tuple(f"f{i}_joint" for i in range(5)),
    fingertip_bodies=tuple(f"f{i}_tip" for i in range(5)),
    palm_body="base",
)
GRID = TaxelCfg()
R, C, PITCH = GRID.rows, GRID.cols, GRID.pitch
# taxel centres in the grid frame [m], (R, C)
TX = (np.arange(R) - (R - 1) / 2)[:, None] * PITCH + np.zeros((1, C))
TY = (np.arange(C) - (C - 1) / 2)[None, :] * PITCH + np.zeros((R, 1))


def splat(contacts, *, grid=GRID, pad_pose=(0, 0, 0, 0, 0, 0, 1.0)):
    """Run the splat kernel on one pad (body 0, grid frame = body frame) touched by an object (body 1).

    Args:
        contacts: (point [m] in the pad's frame, force on the pad [N] in its frame, depth [m]) per contact; the
            contact normal is the pad's +z.

    Returns:
        (rows, cols, 3) array of (normal, shear x, shear y) [N].
    """
    pad = wp.transform(wp.vec3(*pad_pose[:3]), wp.quat(*pad_pose[3:]))
    q = wp.quat(*pad_pose[3:])
    n = len(contacts)
    p0, p1, normal, force = [], [], [], []
    for point, f, depth in contacts:
        p0.append(point)  # on the pad's surface, its body's frame
        p1.append(wp.transform_point(pad, wp.vec3(point[0], point[1], point[2] - depth)))  # object at the origin
        normal.append(wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0)))
        force.append([*wp.quat_rotate(q, wp.vec3(*f)), 0.0, 0.0, 0.0])
    f_lin = np.asarray([f[:3] for f in force], dtype=float).reshape(-1, 3)
    n_arr = np.asarray([list(v) for v in normal], dtype=float).reshape(-1, 3)
    net = f_lin.sum(0)
    net_friction = (f_lin - (f_lin * n_arr).sum(-1, keepdims=True) * n_arr).sum(0)
    v3 = lambda a: wp.array(np.asarray(a, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3)  # noqa: E731
    hit = TaxelContacts()
    hit.count = wp.array([n], dtype=wp.int32)
    hit.shape0, hit.shape1 = wp.zeros(max(n, 1), dtype=wp.int32), wp.ones(max(n, 1), dtype=wp.int32)
    hit.point0, hit.point1 = v3(p0 or [0, 0, 0]), v3(p1 or [0, 0, 0])
    hit.offset0, hit.offset1 = v3(np.zeros((max(n, 1), 3))), v3(np.zeros((max(n, 1), 3)))
    hit.normal = v3(normal or [0, 0, 1])
    hit.force = wp.array(np.asarray(force or [[0] * 6], dtype=np.float32), dtype=wp.spatial_vector)
    hit.pad_force, hit.pad_friction = v3(net).reshape((1, 1)), v3(net_friction).reshape((1, 1))  # the sensor's sums
    pads = TaxelGrid()  # shape 0 on the pad (body 0, pad row 0), shape 1 on the object (body 1); one world
    pads.shape_body, pads.shape_pad_row = wp.array([0, 1], dtype=wp.int32), wp.array([0, -1], dtype=wp.int32)
    pads.pad_body = wp.array([0], dtype=wp.int32)
    pads.frame = wp.array([[0, 0, 0, 0, 0, 0, 1.0]], dtype=wp.transform)
    pads.pads_per_world, pads.bodies_per_world, pads.object_body = 1, 2, 1
    pads.rows, pads.cols, pads.pitch = grid.rows, grid.cols, grid.pitch
    pads.blur, pads.skin_radius = grid.blur, grid.skin_radius
    body_q = wp.array([list(pad), [0, 0, 0, 0, 0, 0, 1.0]], dtype=wp.transform)
    raw = wp.zeros((1, grid.rows * grid.cols), dtype=wp.vec3)
    wp.launch(taxel_clear_kernel, dim=raw.shape, outputs=[raw])
    wp.launch(taxel_splat_kernel, dim=max(n, 1), inputs=[hit, pads, body_q], outputs=[raw])
    return raw.numpy().reshape(grid.rows, grid.cols, 3)


def centroid(pressure):
    total = pressure.sum()
    return (pressure * TX).sum() / total, (pressure * TY).sum() / total


# ---------------------------------------------------------------------------------------------- synthetic contacts
def test_a_press_at_the_grid_centre_gives_a_symmetric_map_that_sums_to_its_force():
    m = splat([((0.0, 0.0, 0.0), (0.0, 0.0, -2.0), 2e-4)])
    p = m[..., 0]
    assert p.sum() == pytest.approx(2.0, rel=1e-4)
    assert np.abs(p - p[::-1, :]).max() < 1e-5 * p.max()  # mirror along the rows
    assert np.abs(p - p[:, ::-1]).max() < 1e-5 * p.max()  # and across
    assert p[4:6, 3].min() == p.max()  # peak at the two taxels around the centre (10 rows: centre between 4, 5)
    assert np.abs(m[..., 1:]).max() < 1e-7  # a straight press: no shear


def test_the_map_is_centred_under_the_contact_point_and_widens_with_depth():
    point = (2.0e-3, -1.5e-3, 0.0)
    shallow = splat([(point, (0, 0, -1.0), 1e-5)])[..., 0]
    deep = splat([(point, (0, 0, -1.0), 1e-3)])[..., 0]
    for p in (shallow, deep):
        assert p.sum() == pytest.approx(1.0, rel=1e-4)
        assert centroid(p) == pytest.approx(point[:2], abs=1e-4)
    # second moment about the contact: the deeper press spreads wider (std² = blur² + skin_radius·depth / 4)
    spread = lambda p: ((TX - point[0]) ** 2 * p + (TY - point[1]) ** 2 * p).sum() / p.sum()  # noqa: E731
    assert spread(deep) > 1.5 * spread(shallow)


def test_a_footprint_over_the_edge_and_a_contact_beyond_it_still_conserve():
    edge = splat([((7.0e-3, 0.0, 0.0), (0, 0, -1.0), 1e-3)])[..., 0]  # last row at 6.75 mm
    beyond = splat([((0.02, -0.01, 0.0), (0, 0, -3.0), 1e-4)])[..., 0]  # far past the corner (+x, -y)
    assert edge.sum() == pytest.approx(1.0, rel=1e-4)
    assert beyond.sum() == pytest.approx(3.0, rel=1e-4)
    assert np.unravel_index(beyond.argmax(), beyond.shape) == (R - 1, 0)  # felt at the nearest corner


def test_a_tangential_push_gives_shear_in_its_direction_and_two_contacts_add_up():
    # the object drags the pad along +x (and a little -y) while pressing 2 N; a second contact presses 1 N
    m = splat([((0.0, 0.0, 0.0), (0.5, -0.2, -2.0), 1e-4), ((-4e-3, 2e-3, 0.0), (0, 0, -1.0), 1e-4)])
    assert m[..., 0].sum() == pytest.approx(3.0, rel=1e-4)
    assert m[..., 1].sum() == pytest.approx(0.5, rel=1e-4) and m[..., 2].sum() == pytest.approx(-0.2, rel=1e-4)
    assert (m[..., 1] >= 0).all()  # the shear map is the pushing contact's footprint
    # the same push on a pad yawed 90 degrees: shear is reported in the pad's frame, unchanged
    s = math.sqrt(0.5)
    rotated = splat([((0.0, 0.0, 0.0), (0.5, -0.2, -2.0), 1e-4)], pad_pose=(0.1, 0.2, 0.3, 0, 0, s, s))
    assert rotated[..., 1].sum() == pytest.approx(0.5, rel=1e-4) and rotated[..., 0].sum() == pytest.approx(2.0)


def test_no_contact_gives_an_all_zero_grid():
    assert not splat([]).any()


def finish(raw, force_out, *, gain=1.0, dropout=0.0, noise=0.0, step=0):
    pads = TaxelGrid()  # the pad model alone: the finish kernel reads nothing else of the grid
    pads.gain, pads.step = wp.array([gain], dtype=float), wp.array([step], dtype=wp.int32)
    pads.force_noise, pads.force_noise_rel, pads.dropout, pads.seed = noise, 0.0, dropout, 7
    out = wp.zeros((1, R * C), dtype=wp.vec3)
    taxels = wp.array(raw.reshape(1, R * C, 3).astype(np.float32), dtype=wp.vec3)
    wp.launch(taxel_finish_kernel, dim=1, inputs=[taxels, wp.array([force_out], dtype=float), pads], outputs=[out])
    return out.numpy().reshape(R, C, 3)


def test_the_pad_model_gain_dead_band_and_dropout_apply_to_the_whole_grid():
    raw = splat([((1e-3, 0.0, 0.0), (0.3, 0.0, -2.0), 1e-4)])
    assert finish(raw, 2.0, gain=1.5) == pytest.approx(1.5 * raw, rel=1e-6)
    assert not finish(raw, 0.0).any()  # the pad reports no contact (below its threshold)
    assert not finish(raw, 2.0, dropout=0.999999).any()  # the pad dropped out this step
    noisy = finish(raw, 2.0, noise=0.05)
    assert (noisy[..., 0] >= 0).all() and not np.allclose(noisy, raw)
    assert noisy[..., 0].sum() == pytest.approx(2.0, abs=4 * 0.05)  # the pad's noise floor over the whole grid


# ---------------------------------------------------------------------------------------------- through the env step
def make_env(*, robot=None, taxels=True, grasp_cache=True, **kw):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=(kw.pop("object"),), device="cpu", **kw)
    cfg.scene.robot = robot
    cfg.use_grasp_cache = grasp_cache
    cfg.tactile.taxels = TaxelCfg() if taxels else None
    return tacbpm_tasks.make_from_cfg(cfg)


def clean_pad_force(env):
    """The pad magnitudes before smoothing, gain and noise: |net force - its tangential part| [N], (N, 5)."""
    sc = env.scene
    f = wp.to_torch(sc.sensor.force_matrix).view(env.num_envs, env.num_pads, -1, 3)[:, :, 0]
    ft = wp.to_torch(sc.sensor.force_matrix_friction).view(env.num_envs, env.num_pads, -1, 3)[:, :, 0]
    return (f - ft).norm(dim=-1)


def place_on_pad0(env, points, z, quat=(0.0, 0.0, 0.0, 1.0)):
    """Put the object at ``points`` (N, 2) [m] in pad 0's frame (yawed 0.5 rad), ``z`` above the pad's origin."""
    yaw = 0.5
    c, s = math.cos(yaw), math.sin(yaw)
    p = torch.as_tensor(points, dtype=torch.float32)
    world = torch.stack((c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], torch.full_like(p[:, 0], z)), -1)
    sc = env.scene
    sc.joint_q[:, env.obj_coord : env.obj_coord + 3] = env.palm_pos + world
    sc.joint_q[:, env.obj_coord + 3 : env.obj_coord + 7] = torch.tensor(quat)
    sc.joint_qd[:] = 0.0
    sc.reset_worlds(torch.ones(env.num_envs, dtype=torch.bool))


def test_a_sphere_resting_on_a_flat_pad_presses_a_map_centred_under_it():
    env = make_env(object="sphere_0.5", robot=BOX_HAND, grasp_cache=False, num_envs=2)
    points = [(0.0, 0.0), (2.5e-3, -1.5e-3)]  # world 0 on the grid's centre, world 1 off it
    place_on_pad0(env, points, 0.005 + 0.02 - 1e-4)  # pad top 5 mm above its origin, sphere radius 2 cm
    hold = env.normalize_joint(env.joint_target).clone()
    for _ in range(4):
        env.step(hold)
    grid, clean = env.tactile_taxels, clean_pad_force(env)
    weight = env.object_mass * 9.81
    p = grid[:, 0, ..., 0].numpy()
    assert p.sum((1, 2)) == pytest.approx(clean[:, 0].tolist(), rel=1e-4)  # conserved: the pad's normal force
    assert p.sum((1, 2)) == pytest.approx(weight.tolist(), rel=0.02)
    # the hinged pad yields a little under the load and the sphere starts rolling along x: the map follows
    # the contact point (the pad's reported one, its frame) and stays where the sphere was put within 0.5 mm
    contact = env.tactile[1][:, 0, :2]
    for w, point in enumerate(points):
        assert centroid(p[w]) == pytest.approx(contact[w].tolist(), abs=2e-4)
        assert centroid(p[w]) == pytest.approx(point, abs=5e-4)
    assert np.abs(p[0] - p[0, :, ::-1]).max() < 1e-3 * p[0].max()  # on the centre line: symmetric across
    assert (grid[:, 1:] == 0).all()  # untouched pads: all-zero grids
    assert (grid[:, 0, ..., 1:].abs().sum((-1, -2, -3)) < 0.05 * weight).all()  # at rest: (almost) no shear


def test_a_block_on_a_tilted_pad_shears_it_downhill_and_not_when_level():
    env = make_env(object="block_14", robot=BOX_HAND, grasp_cache=False, num_envs=1)
    place_on_pad0(env, [(0.0, 0.0)], 0.005 + 0.0125)
    level = env.normalize_joint(env.joint_target).clone()
    for _ in range(10):
        env.step(level)
    grid = env.tactile_taxels[0, 0]
    weight = float(env.object_mass[0]) * 9.81
    assert float(grid[..., 0].sum()) == pytest.approx(weight, rel=0.02)
    assert float(grid[..., 1:].sum((0, 1)).norm()) < 0.02 * weight  # at rest on a level pad: no shear
    # tilt pad 0 by +0.2 rad about its y axis: its +x end goes down, the resting block pushes it that way
    tilt = 0.2
    target = env.joint_target.clone()
    target[0, 0] = tilt
    for _ in range(20):
        env.step(env.normalize_joint(target))
    grid = env.tactile_taxels[0, 0]
    shear = grid[..., 1:].sum((0, 1))
    assert float(shear[0]) == pytest.approx(weight * math.sin(tilt), rel=0.1)
    assert abs(float(shear[1])) < 0.1 * float(shear[0])
    assert float(grid[..., 0].sum()) == pytest.approx(float(clean_pad_force(env)[0, 0]), rel=1e-4)


@pytest.fixture(scope="module")
def hand_env():
    return make_env(object="sphere_1.0", num_envs=4, seed=2, play=True)


def test_the_default_hand_grids_conserve_its_pad_forces(hand_env):
    env = hand_env
    closed = (env.normalize_joint(env.joint_target) + 0.15).clamp(-1, 1)
    for _ in range(5):
        obs, *_ = env.step(closed)
    grid = env.tactile_taxels
    assert grid.shape == (4, 5, R, C, 3) and obs["student_taxels"].shape == (4, 5 * R * C * 3)
    assert torch.equal(obs["student_taxels"], grid.flatten(1))
    assert obs["student"].shape == (4, 192)
    touching = env.tactile[0] > 0
    assert touching.sum() >= 6
    total = grid[..., 0].sum((-1, -2))
    # every pad's grid sums to its magnitude before noise (gain 1), however many contacts it has
    assert total[touching] == pytest.approx(clean_pad_force(env)[touching].tolist(), rel=1e-4)
    assert (grid[~touching] == 0).all()


def test_the_step_with_taxels_makes_no_host_reads_and_a_physics_reset_leaves_finite_grids(hand_env):
    env = hand_env
    env.scene.joint_qd[1, 0] = float("nan")  # a physics reset in world 1
    g = torch.Generator().manual_seed(0)
    with forbid_host_reads():
        obs, *_ = env.step(torch.rand(4, env.num_actions, generator=g) * 2 - 1)
        for _ in range(2):
            obs, *_ = env.step(torch.rand(4, env.num_actions, generator=g) * 2 - 1)
    assert env.nonfinite_resets == 1
    assert torch.isfinite(env.tactile_taxels).all() and torch.isfinite(obs["student_taxels"]).all()


def test_the_student_group_is_the_same_with_taxels_on_and_off():
    envs = [make_env(object="sphere_1.0", num_envs=2, seed=3, taxels=on) for on in (False, True)]
    assert "student_taxels" not in set(envs[0].get_observations().keys())
    assert envs[0].obs_layout["student"] == envs[1].obs_layout["student"]
    g = torch.Generator().manual_seed(1)
    for _ in range(4):
        a = torch.rand(2, envs[0].num_actions, generator=g) * 2 - 1
        off, on = (env.step(a)[0]["student"] for env in envs)
        assert torch.equal(off, on)
    assert (envs[1].tactile_taxels[..., 0].sum((-1, -2)) > 0).any()  # the grids did see contacts


def test_a_hand_without_pad_shapes_gets_grids_on_its_fingertips(repo_root):
    spec = tacbpm_tasks.load_hand_spec(repo_root / "robots/leap16_hand/hand.yaml")
    env = make_env(object="sphere_0.6", robot=spec, num_envs=4, seed=2, play=True)
    for _ in range(5):
        env.step(env.normalize_joint(env.joint_target))
    grid, touching = env.tactile_taxels, env.tactile[0] > 0
    assert grid.shape == (4, 5, R, C, 3) and env.get_observations()["student"].shape == (4, 3 * (16 + 16 + 5 + 15))
    assert touching.any()
    # mesh fingertips pressed into the sphere: dozens of contacts per pad with normals spread over 90 degrees;
    # the few pressing against the pad's net normal make negative pressure that the reported grid clips at 0
    clean = clean_pad_force(env)[touching].tolist()
    assert env.scene.taxel_clean[..., 0].sum((-1, -2))[touching] == pytest.approx(clean, rel=1e-4)
    assert grid[..., 0].sum((-1, -2))[touching] == pytest.approx(clean, rel=5e-3)
    assert (grid[~touching] == 0).all()


def test_invalid_grids_are_refused():
    for bad, key in ((dict(rows=0), "rows"), (dict(pitch=0.0), "pitch"), (dict(row_axis=(0, 0, 2)), "row_axis")):
        cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=1, device="cpu")
        cfg.tactile.taxels = dataclasses.replace(TaxelCfg(), **bad)
        with pytest.raises(ValueError, match=f"tactile.taxels.{key}"):
            cfg.validate()
