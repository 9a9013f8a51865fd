"""AxisRotation: command observation and the rotation accumulators."""

import math

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.envs.axis_rotation import AXIS_COMMANDS, rotation_vector
from tacbpm_tasks.mdp.quat import quat_from_axis_angle, quat_mul


@pytest.fixture(scope="module")
def env():
    return tacbpm_tasks.make("AxisRotation", object="sphere_0.5", num_envs=2, seed=1)


def spin(env, axis_per_world, step_angle, steps):
    """Scripted object rotation: turn each world's object by step_angle about its axis every step."""
    axes = torch.tensor(axis_per_world, dtype=torch.float)
    dq = quat_from_axis_angle(axes, torch.full((2,), step_angle))
    for _ in range(steps):
        env.object_quat = quat_mul(dq, env.object_quat)
        env._update_task()


def test_command_is_a_signed_unit_axis_in_the_goal_group(env):
    goal = env.get_observations()["goal"]
    assert goal.shape == (2, 3)
    assert torch.allclose(goal.abs().sum(-1), torch.ones(2))
    assert len(AXIS_COMMANDS) == 6


def test_scripted_rotation_about_plus_and_minus_z(env):
    env.cfg.command.fixed_command = 4  # +z for both worlds
    env._reset_task(torch.ones(2, dtype=torch.bool))
    # world 0 turns about +z, world 1 about -z, 0.3 rad per step for 30 steps (9 rad: wraps past 2 pi)
    spin(env, [[0, 0, 1.0], [0, 0, -1.0]], 0.3, 30)
    assert env.signed_angle[0].item() == pytest.approx(9.0, abs=1e-3)
    assert env.total_angle[0].item() == pytest.approx(9.0, abs=1e-3)
    assert env.perp_angle[0].item() == pytest.approx(0.0, abs=1e-3)
    assert env.signed_angle[1].item() == pytest.approx(-9.0, abs=1e-3)
    extras = env._task_extras()
    assert extras["axis_success"].tolist() == [True, False]  # > 180 deg about the commanded axis


def test_rotation_about_a_perpendicular_axis_is_perpendicular(env):
    env.cfg.command.fixed_command = 4
    env._reset_task(torch.ones(2, dtype=torch.bool))
    spin(env, [[1.0, 0, 0], [0, 1.0, 0]], 0.1, 10)
    assert env.signed_angle.abs().max().item() < 1e-4
    assert env.perp_angle.tolist() == pytest.approx([1.0, 1.0], abs=1e-3)


def test_a_command_switch_resets_the_accumulators(env):
    env.cfg.command.fixed_command = -1
    env.cfg.command.switch_every = 0.25  # 5 control steps
    env._reset_task(torch.ones(2, dtype=torch.bool))
    spin(env, [[0, 0, 1.0], [0, 0, 1.0]], 0.1, 4)
    assert (env.total_angle > 0.35).all()
    spin(env, [[0, 0, 1.0], [0, 0, 1.0]], 0.1, 1)  # the 5th step switches: accumulators start again
    assert (env.total_angle == 0).all() and (env.command_steps == 0).all()
    spin(env, [[0, 0, 1.0], [0, 0, 1.0]], 0.1, 2)
    assert env.total_angle.tolist() == pytest.approx([0.2, 0.2], abs=1e-4)
    env.cfg.command.switch_every = 0.0


def test_rotation_vector_is_the_log_map():
    q = quat_from_axis_angle(torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([2.5]))
    assert rotation_vector(q).tolist()[0] == pytest.approx([0.0, 2.5, 0.0], abs=1e-5)
    assert rotation_vector(-q).tolist()[0] == pytest.approx([0.0, 2.5, 0.0], abs=1e-5)
    assert rotation_vector(torch.tensor([[0.0, 0.0, 0.0, 1.0]])).abs().max() == 0
    assert math.isclose(
        rotation_vector(quat_from_axis_angle(torch.tensor([[1.0, 0, 0]]), torch.tensor([math.pi]))).norm().item(),
        math.pi,
        abs_tol=1e-5,
    )
