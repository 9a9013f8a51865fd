"""Every registered task satisfies ``TaskEnv``, the contract ``tacbpm`` reads environments through."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks import TaskEnv


@pytest.mark.parametrize("task", tacbpm_tasks.list_tasks())
def test_every_task_is_a_task_env_and_resets_worlds_on_request(task):
    env = tacbpm_tasks.make(task, num_envs=2)
    assert isinstance(env, TaskEnv)
    for _ in range(3):
        env.step(env.normalize_joint(env.joint_target))
    assert (env.episode_length_buf == 3).all()
    obs = env.reset_worlds(torch.tensor([False, True]))
    assert env.episode_length_buf.tolist() == [3, 0]
    assert torch.equal(obs["student"], env.get_observations()["student"])  # what the next action sees
    if task == "AxisRotation":
        env.set_command(torch.tensor([True, False]), 4)
        assert int(env.command[0]) == 4


def test_an_object_without_the_contract_is_not_a_task_env():
    class NotAnEnv:
        num_envs = 2

    assert not isinstance(NotAnEnv(), TaskEnv)
