"""The environment step never reads the device from the host (fixed shapes, device-side statistics)."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.testing import HostReadError, forbid_host_reads


@pytest.mark.parametrize(
    "read",
    [
        lambda t: bool((t > 0.5).any()),  # `if done.any():`
        lambda t: t[t > 0.5],
        lambda t: t.nonzero(),
        lambda t: int(t.sum()),
        lambda t: t.sum().item(),
        lambda t: torch.unique(t),
        lambda t: t.masked_select(t > 0.5),
        lambda t: t.repeat_interleave(torch.tensor([1, 2, 1, 0])),
    ],
)
def test_the_guard_catches_host_reads(read):
    with pytest.raises(HostReadError), forbid_host_reads():
        read(torch.rand(4))


def test_the_guard_lets_fixed_shape_work_through():
    t = torch.rand(4)
    with forbid_host_reads():
        m = t > 0.5
        u = torch.where(m, t, 0.0).masked_fill(~m, 1.0)
        u[torch.tensor([0, 2])] = 3.0
        u.index_add_(0, torch.tensor([1, 1]), torch.ones(2))
    expected = [3.0, (t[1].item() if t[1] > 0.5 else 1.0) + 2.0, 3.0, t[3].item() if t[3] > 0.5 else 1.0]
    assert u.tolist() == pytest.approx(expected)  # the work was done, not only left unguarded


@pytest.mark.parametrize("task", tacbpm_tasks.list_tasks())
def test_env_step_makes_no_host_reads_including_resets_and_new_goals(task):
    env = tacbpm_tasks.make(task, num_envs=4, seed=2)
    g = torch.Generator().manual_seed(0)
    env.step(torch.zeros(4, env.num_actions))
    env.episode_length_buf[:2] = env.max_episode_length - 1  # two episodes end inside the guarded steps
    if hasattr(env, "goal_quat") and env.goal_quat.shape[-1] == 4 and task == "InHandAnyPose":
        env.goal_quat[2] = env.object_quat[2]  # a reached goal: the next one is drawn in the step
    env.scene.joint_qd[3, 0] = float("nan")  # a physics reset
    with forbid_host_reads():
        for _ in range(4):
            obs, *_ = env.step(torch.rand(4, env.num_actions, generator=g) * 2 - 1)
    assert env.pop_episode_log()[0]["Episode_Termination/nonfinite"] == 1.0
    assert all(torch.isfinite(v).all() for v in obs.values())
