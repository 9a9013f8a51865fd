"""The goal-angle curriculum: per-attempt decisions, windows that grow with the worlds, one per partition."""

import math

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.config import CurriculumCfg
from tacbpm_tasks.mdp.curriculum import GoalCurriculum
from tacbpm_tasks.mdp.quat import quat_mul


def make(partition, k, **kw):
    cfg = CurriculumCfg(**{"window": 1, "attempts_per_world": 1.0, **kw})
    return GoalCurriculum(cfg, 0.2, torch.tensor(partition), k)


def test_a_decision_waits_for_a_window_of_attempts_per_world():
    cur = make([0] * 8, 1)  # 8 worlds: 8 attempts per decision
    yes = torch.ones(8, dtype=torch.bool)
    half = torch.tensor([True, False] * 4)
    cur.record(half, half)  # 4 attempts, all successes: no decision yet
    assert cur.max_angle.tolist() == pytest.approx([0.8])
    cur.record(half, half)  # 8 attempts, 100 %: widen
    assert cur.max_angle.tolist() == pytest.approx([1.0])
    cur.record(yes, half)  # 8 attempts, 50 % < 60 %: stay
    assert cur.max_angle.tolist() == pytest.approx([1.0])
    assert cur.tolerance.item() == pytest.approx(0.4 - 0.2 * (0.2 / (math.pi - 0.8)), rel=1e-5)


def test_the_window_has_a_floor_and_retreat_is_optional():
    cur = make([0, 0], 1, window=4, retreat_rate=0.3)
    fail = torch.ones(2, dtype=torch.bool)
    cur.max_angle[:] = 1.2
    cur.record(fail, ~fail)
    assert cur.max_angle.item() == pytest.approx(1.2)  # 2 < 4 attempts
    cur.record(fail, ~fail)
    assert cur.max_angle.item() == pytest.approx(1.0)  # 0 % < 30 %: one step back


def test_partitions_advance_independently():
    cur = make([0, 1, 0, 1], 2)  # strided: worlds 0, 2 in partition 0
    attempt = torch.ones(4, dtype=torch.bool)
    cur.record(attempt, torch.tensor([True, False, True, False]))
    assert cur.max_angle.tolist() == pytest.approx([1.0, 0.8])
    assert cur.world_max_angle().tolist() == pytest.approx([1.0, 0.8, 1.0, 0.8])


def test_state_roundtrip_and_the_single_number_state_of_earlier_versions():
    cur = make([0, 1], 2)
    cur.max_angle = torch.tensor([1.4, 2.0])
    other = make([0, 1], 2)
    other.load_state_dict(cur.state_dict())
    assert other.max_angle.tolist() == pytest.approx([1.4, 2.0])
    other.load_state_dict({"max_angle": 2.2, "done": 3, "success": 1})
    assert other.max_angle.tolist() == pytest.approx([2.2, 2.2])
    with pytest.raises(ValueError, match="partitions"):
        make([0, 1, 2], 3).load_state_dict(cur.state_dict())


def test_one_teacher_partitions_successes_widen_only_its_own_curriculum():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5", "sphere_1.0"), num_envs=4, seed=6)
    cfg.curriculum.per_object, cfg.curriculum.window = True, 1
    env = tacbpm_tasks.make_from_cfg(cfg)
    start = env.curriculum.max_angle.clone()
    far = torch.tensor([1.0, 0.0, 0.0, 0.0])
    # partition 0 (worlds 0, 2) reaches its goals; partition 1 (worlds 1, 3) abandons them
    env.goal_quat[0::2] = env.object_quat[0::2]
    env.goal_quat[1::2] = quat_mul(far.expand(2, 4), env.object_quat[1::2])
    env.goal_steps[1::2] = env.cfg.termination.goal_timeout - 1
    env.step(env.normalize_joint(env.joint_target))
    step = cfg.curriculum.angle_step
    assert env.curriculum.max_angle.tolist() == pytest.approx([start[0].item() + step, start[1].item()])
    _, parts = env.pop_episode_log(2)
    assert parts[0]["Attempts/success_rate"] == 1.0 and parts[1]["Attempts/success_rate"] == 0.0
    assert parts[0]["Curriculum/max_goal_angle"] > parts[1]["Curriculum/max_goal_angle"]
    assert env.state_dict()["curriculum"]["max_angle"] == pytest.approx(env.curriculum.max_angle.tolist())
