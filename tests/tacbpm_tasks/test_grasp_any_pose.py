"""Grasp-to-AnyPose on CPU: the arm-hand embodiment, keypoints, goals, errors, table contact and drops."""

import math

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.assets import tacbpm_arm_hand_constants as ac
from tacbpm_tasks.assets import tacbpm_hand_constants as hc
from tacbpm_tasks.mdp.quat import quat_from_axis_angle, quat_mul, quat_rotate
from tacbpm_tasks.mdp.rewards import table_contact

N = 4


@pytest.fixture(scope="module")
def env():
    return tacbpm_tasks.make("GraspAnyPose", num_envs=N, seed=1)


def test_action_is_29d_hand_then_arm(env):
    assert env.num_actions == 29 == len(hc.JOINT_NAMES) + len(ac.ARM_JOINT_NAMES)
    assert env.hand.joint_names[:22] == hc.JOINT_NAMES and env.hand.joint_names[22:] == ac.ARM_JOINT_NAMES
    assert env.relative_joint_mask.tolist() == [False] * 22 + [True] * 7
    layout = env.obs_layout["student"]
    assert list(layout) == ["q", "u", "palm_pose", "object_keypoints", "tactile_force", "tactile_position"]
    frame = 29 + 29 + 7 + 4 * 3 + 5 + 15
    assert env.get_observations()["student"].shape == (N, 3 * frame)
    assert env.get_observations()["goal"].shape == (N, 12)


def test_zero_arm_action_holds_the_arm_and_the_object_rests_on_the_table(env):
    arm = env.joint_target[:, 22:].clone()
    a = torch.zeros(N, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    for _ in range(20):
        _, _, done, _ = env.step(a)
    assert not done.any()
    assert torch.allclose(env.joint_target[:, 22:], arm)  # zero increments keep the arm's targets
    pos, _ = env._object_world()
    assert (pos[:, 2] - env.rest_height).abs().max() < 0.01  # lying on the table top
    assert env.nonfinite_resets == 0


def test_keypoint_distance_is_zero_at_the_goal_and_reaching_it_gives_the_next_goal(env):
    pos, quat = env._object_world()
    env.goal_pos[:] = pos
    env.goal_quat[:] = quat
    env._measure()
    assert env.kp_dist.max() < 1e-5
    assert env.pos_err.max() < 1e-5 and env.rot_err.max() < 1e-3
    before = env.goals_reached.clone()
    a = torch.zeros(N, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    _, _, done, extras = env.step(a)
    assert extras["success"].all() and not done.any()  # training setting: the episode goes on
    assert (env.goals_reached == before + 1).all()
    assert (env.goal_pos - pos).abs().max() > 1e-3 and env.kp_dist.min() > 0.0  # a new goal was drawn
    assert (extras["pos_err_cm"] < 0.5).all()  # the errors of the reached goal, not of the next one


def test_errors_are_capped_at_20_cm_and_20_degrees(env):
    pos, quat = env._object_world()
    env.goal_pos[:] = pos + torch.tensor([0.0, 0.0, 0.3])  # 30 cm above
    axis = torch.tensor([[1.0, 0.0, 0.0]]).expand(N, -1)
    env.goal_quat[:] = quat_mul(quat_from_axis_angle(axis, torch.full((N,), math.radians(90.0))), quat)
    a = torch.zeros(N, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    _, _, _, extras = env.step(a)
    assert torch.allclose(extras["pos_err_cm"], torch.full((N,), 20.0))
    assert torch.allclose(extras["rot_err_deg"], torch.full((N,), 20.0))
    assert (extras["rot_err"] > math.radians(80)).all()


def test_pushing_the_arm_into_the_table_is_sensed_and_penalized():
    env = tacbpm_tasks.make("GraspAnyPose", num_envs=2, seed=2)
    assert (table_contact(env) == 0).all()
    a = torch.zeros(2, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    names = env.hand.joint_names
    a[:, names.index("arm_joint2")] = 0.5  # shoulder forward: the hand goes down ...
    a[:, names.index("arm_joint7")] = -1.0  # ... while the wrist turns the hand's back onto the table
    touched = torch.zeros(2, dtype=torch.bool)
    for _ in range(40):
        env.step(a)
        touched |= table_contact(env) > 0
    assert touched.all()


def test_tool_placed_in_the_closing_hand_is_held():
    env = tacbpm_tasks.make("GraspAnyPose", object="rubber_hammer", num_envs=2, seed=0)
    sc = env.scene
    # the handle across the fingers (along the palm's y), 7.5 cm out along the fingers, 2.5 cm off the palm
    axis = torch.tensor([[1.0, 0.0, 0.0]]).expand(2, -1)
    quat = quat_mul(env.palm_quat, quat_from_axis_angle(axis, torch.full((2,), -math.pi / 2)))
    pos = env.palm_pos + quat_rotate(env.palm_quat, torch.tensor([[0.075, 0.0, 0.025]]).expand(2, -1))
    sc.joint_q[:, env.obj_coord : env.obj_coord + 3] = pos
    sc.joint_q[:, env.obj_coord + 3 : env.obj_coord + 7] = quat
    sc.joint_qd[:] = 0.0
    sc.reset_worlds(torch.ones(2, dtype=torch.bool))
    start = sc.body_q[:, env.obj_body, :3].clone()
    a = torch.zeros(2, env.num_actions)
    a[:, :22] = 0.6  # close every hand joint to 80 % of its range; zero arm increments
    for _ in range(60):  # 3 s
        _, _, done, _ = env.step(a)
        assert not done.any()
    moved = (sc.body_q[:, env.obj_body, :3] - start).norm(dim=-1)
    assert (moved < 0.05).all(), f"the hammer slid {moved.tolist()} m out of the closed hand"  # free fall: 44 m


def test_object_off_the_table_is_a_drop():
    env = tacbpm_tasks.make("GraspAnyPose", num_envs=2, seed=3)
    far = env.table_origin + torch.tensor([0.0, 0.0, -0.2])  # below the table top
    env.scene.joint_q[0, env.obj_coord : env.obj_coord + 3] = far
    env.scene.reset_worlds(torch.tensor([True, False]))
    a = torch.zeros(2, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    _, _, done, extras = env.step(a)
    assert extras["drop"].tolist() == [True, False] and done.tolist() == [1, 0]


def test_evaluation_setting_ends_the_episode_at_the_goal():
    cfg = tacbpm_tasks.load_env_cfg("GraspAnyPose", objects=("small_hammer",), num_envs=2, device="cpu", play=True)
    assert cfg.termination.continue_after_success is False
    env = tacbpm_tasks.make_from_cfg(cfg)
    pos, quat = env._object_world()
    env.goal_pos[:], env.goal_quat[:] = pos, quat
    a = torch.zeros(2, env.num_actions)
    a[:, :22] = env.normalize_joint(env.joint_target)[:, :22]
    _, _, done, extras = env.step(a)
    assert extras["success"].all() and done.all()


def test_grasp_task_needs_its_table():
    cfg = tacbpm_tasks.load_env_cfg("GraspAnyPose", objects=("small_hammer",), num_envs=2, device="cpu")
    cfg.scene.table.enabled = False
    with pytest.raises(ValueError, match="scene.table.enabled"):
        tacbpm_tasks.make_from_cfg(cfg)
