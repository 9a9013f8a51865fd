"""Tactile readings from real contacts: a known press on a flat pad, and a hand closing on a sphere."""

import math

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks import HandSpec
from tacbpm_tasks.mdp.quat import quat_rotate_inv

BOX_HAND = HandSpec(
    path=str(__import__("pathlib").Path(__file__).parent / "data" / "box_pad_hand.xml"),
    joint_names=tuple(f"f{i}_joint" for i in range(5)),
    fingertip_bodies=tuple(f"f{i}_tip" for i in range(5)),
    palm_body="base",
)


def test_user_hand_block_resting_on_one_pad_reads_its_weight_at_its_centre_of_mass():
    env = tacbpm_tasks.make("InHandAnyPose", object="block_14", num_envs=2, robot=BOX_HAND)
    assert env.num_actions == 5 and env.get_observations()["student"].shape == (2, 3 * (2 * 5 + 5 + 15))
    sc = env.scene
    # block_14 (5 x 5 x 2.5 cm, 31.25 g) lying flat on pad 0 (6 x 6 cm, top 5 mm above its origin, yawed 0.5 rad),
    # its centre offset by (4, -3) mm from the pad centre
    offset = torch.tensor([0.004, -0.003, 0.005 + 0.0125])
    sc.joint_q[:, env.obj_coord : env.obj_coord + 3] = env.palm_pos + offset
    sc.joint_q[:, env.obj_coord + 3 : env.obj_coord + 7] = torch.tensor([0.0, 0.0, 0.0, 1.0])
    sc.joint_qd[:] = 0.0
    sc.reset_worlds(torch.ones(2, dtype=torch.bool))
    hold = env.normalize_joint(env.joint_target).clone()
    for _ in range(30):  # 1.5 s: the block settles and the EMA converges
        env.step(hold)
    force, pos = sc.tactile_force, sc.tactile_position
    weight = env.object_mass * 9.81
    assert force[:, 0] == pytest.approx(weight.tolist(), rel=0.02)
    assert (force[:, 1:] == 0).all() and (pos[:, 1:] == 0).all()  # untouched pads report nothing
    # the normal force passes through the centre of mass: in the pad's (yawed) frame
    yaw = 0.5
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = offset[0].item(), offset[1].item()
    expected = [c * dx + s * dy, -s * dx + c * dy, 0.005]
    for w in range(2):
        assert pos[w, 0].tolist() == pytest.approx(expected, abs=0.0015)


def test_closing_the_hand_on_a_sphere_lights_up_the_touching_pads_only():
    # start from cached grasps of the 8 cm sphere, then close every joint further for 1.5 s
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_1.0", num_envs=4, seed=1, play=True)
    sc = env.scene
    closed = (env.normalize_joint(env.joint_target) + 0.15).clamp(-1, 1)
    for _ in range(30):
        env.step(closed)
    raw = sc.raw_pad_force.norm(dim=-1)
    touching = raw > 2 * env.cfg.tactile.threshold
    free = raw == 0.0
    assert touching.sum() >= 8, f"expected several pads in contact, raw forces {raw}"
    assert (sc.tactile_force[touching] > 0).all()
    assert (sc.tactile_force[free] == 0).all() and (sc.tactile_position[free] == 0).all()
    # reported positions lie on the fingertip (pad sphere or the distal phalanx behind it)
    assert (sc.tactile_position[touching].norm(dim=-1) < 0.03).all()
    # contact positions seen from the pads point towards the sphere
    obj_in_pad = quat_rotate_inv(
        sc.body_q[:, env.fingertip_body_idx, 3:],
        sc.body_q[:, [env.obj_body], :3] - sc.body_q[:, env.fingertip_body_idx, :3],
    )
    cos = torch.nn.functional.cosine_similarity(obj_in_pad[touching], sc.tactile_position[touching], dim=-1)
    assert (cos > 0).all()
