"""The palm-frame kernel against the quaternion formulas, and its blow-up detection, on CPU."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.mdp.quat import quat_conj, quat_mul, quat_rotate, random_quat
from tacbpm_tasks.sim.kinematics import MAX_SANE_VELOCITY


@pytest.fixture(scope="module")
def env():
    # the arm-hand task: the palm rides an arm, so its frame is a real rotation, not the identity
    return tacbpm_tasks.make("GraspAnyPose", num_envs=4, seed=1)


def reference(env):
    """The palm-frame state written out with the torch quaternion helpers (the kernel's specification)."""
    sc = env.scene
    frame = torch.tensor(env.scene.hand_layout.palm_frame)
    palm = sc.body_q[:, sc.hand_layout.palm_body]
    palm_pos = palm[:, :3] + quat_rotate(palm[:, 3:], frame[:3].expand(4, 3))
    palm_quat = quat_mul(palm[:, 3:], frame[3:].expand(4, 4))
    inv = quat_conj(palm_quat)
    obj, twist = sc.body_q[:, env.obj_body], sc.body_qd[:, env.obj_body]
    tips = sc.body_q[:, env.fingertip_body_idx]
    inv5 = inv.unsqueeze(1).expand(-1, env.num_pads, -1)
    q = sc.joint_q[:, env.hand_coords]
    qd = sc.joint_qd[:, env.hand_dofs]
    torque = env._joint_ke * (env.joint_target - q) - env._joint_kd * qd
    return {
        "palm_pos": palm_pos,
        "palm_quat": palm_quat,
        "object_pos": quat_rotate(inv, obj[:, :3] - palm_pos),
        "object_quat": quat_mul(inv, obj[:, 3:]),
        "object_linvel": quat_rotate(inv, twist[:, :3]),
        "object_angvel": quat_rotate(inv, twist[:, 3:]),
        "fingertip_pos": quat_rotate(inv5, tips[..., :3] - palm_pos.unsqueeze(1)),
        "fingertip_quat": quat_mul(inv5, tips[..., 3:]),
        "joint_pos": q,
        "joint_pos_norm": env.normalize_joint(q),
        "joint_vel": qd,
        "joint_torque": torque.clamp(-env.effort_limit, env.effort_limit),
    }


def randomize(env, seed):
    sc, g = env.scene, torch.Generator().manual_seed(seed)
    n, b = sc.body_q.shape[:2]
    sc.body_q[..., :3] = torch.randn(n, b, 3, generator=g)
    sc.body_q[..., 3:] = random_quat(n * b, generator=g, device="cpu").view(n, b, 4)
    sc.body_qd.copy_(torch.randn(sc.body_qd.shape, generator=g))
    sc.joint_q.copy_(torch.randn(sc.joint_q.shape, generator=g))
    sc.joint_qd.copy_(torch.randn(sc.joint_qd.shape, generator=g))
    env.joint_target = torch.randn(env.joint_target.shape, generator=g) * 3.0  # some torques past the limit


def test_palm_frame_state_matches_the_quaternion_formulas(env):
    randomize(env, seed=0)
    want = reference(env)
    assert env._update_kinematics() is None  # no blow-up detection outside the step
    for name, value in want.items():
        got = getattr(env, name)
        assert got.shape == value.shape, name
        torch.testing.assert_close(got, value, rtol=1e-5, atol=1e-5, msg=name)
    assert (env.joint_torque.abs() == env.effort_limit).any()  # the clamp was exercised
    assert not torch.allclose(want["palm_quat"], torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(4, 4))


def test_blowups_are_found_cleaned_and_only_there(env):
    randomize(env, seed=1)
    sc = env.scene
    healthy = [t[0].clone() for t in (sc.joint_q, sc.joint_qd, sc.body_q, sc.body_qd)]
    sc.body_q[1, 2, 4] = float("nan")
    sc.tactile_force[2, 3] = float("inf")
    sc.joint_qd[3, 1] = 2 * MAX_SANE_VELOCITY  # finite but runaway
    sc.body_qd[0, 0, 0] = float("nan")  # cleaned, yet not a blow-up (as before: twists are only cleaned)
    bad = env._update_kinematics(detect_blowups=True)
    assert bad.tolist() == [False, True, True, True]
    for t in (sc.joint_q, sc.joint_qd, sc.body_q, sc.body_qd, sc.tactile_force, sc.tactile_position):
        assert torch.isfinite(t).all()
    assert (sc.joint_qd[1:] == 0).all() and sc.body_q[1, 2, 4] == 0 and sc.tactile_force[2, 3] == 0
    for before, after in zip(healthy[:3], (sc.joint_q[0], sc.joint_qd[0], sc.body_q[0]), strict=True):
        assert torch.equal(before, after)
    assert sc.body_qd[0, 0, 0] == 0 and torch.equal(sc.body_qd[0, 1:], healthy[3][1:])
    # the state read after cleaning: finite everywhere
    assert all(torch.isfinite(v).all() for v in reference(env).values())
    assert torch.isfinite(env.object_pos).all() and torch.isfinite(env.joint_torque).all()
