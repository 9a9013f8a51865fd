"""Offscreen video: frames of a CPU rollout with the object and goal triads, written to a file."""

import numpy as np
import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.mdp.quat import quat_from_axis_angle, quat_mul
from tacbpm_tasks.video import VideoRenderer, contact_arrow_length, status_lines, write_video


@pytest.fixture(scope="module")
def env():
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_1.0", num_envs=2, seed=3, play=True)
    for _ in range(3):
        env.step(env.normalize_joint(env.joint_target))
    return env


def test_twenty_frames_of_a_rollout_become_a_video(env, tmp_path):
    import imageio_ffmpeg

    renderer = VideoRenderer(env, worlds=(0, 1), width=160, height=120)
    frames = []
    for _ in range(20):
        env.step(env.normalize_joint(env.joint_target))
        frames.append(renderer.render([status_lines(env, w, {"success": 1}) for w in (0, 1)]))
    renderer.close()
    assert frames[0].shape == (120, 320, 3) and frames[0].dtype == np.uint8
    path = write_video(tmp_path / "rollout.mp4", frames, fps=20)
    frames_read, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    meta = next(imageio_ffmpeg.read_frames(str(path)))
    assert frames_read == 20 and tuple(meta["size"]) == (320, 120)
    gif = write_video(tmp_path / "rollout.gif", frames[:5], fps=20)
    assert gif.stat().st_size > 0
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        write_video(tmp_path / "rollout.avi", frames, fps=20)


def test_object_and_goal_triads_show_where_the_orientations_differ(env):
    renderer = VideoRenderer(env, worlds=(0,), width=320, height=240)
    env.goal_quat[0] = env.object_quat[0]
    plain = renderer.render(triads=False)
    same = renderer.render()
    z = torch.tensor([[0.0, 0.0, 1.0]])
    env.goal_quat[0] = quat_mul(quat_from_axis_angle(z, torch.tensor([1.6])), env.object_quat[:1])[0]
    turned = renderer.render()
    renderer.close()

    def changed(a, b, rows):
        return (np.abs(a[rows].astype(int) - b[rows].astype(int)).sum(-1) > 60).sum()

    top, bottom = slice(30, 120), slice(120, 200)  # the goal ghost is above the hand, the object in it
    assert changed(plain, same, top) > 30 and changed(plain, same, bottom) > 30  # both triads are drawn
    assert changed(same, turned, top) > 30  # the goal triad turned with the goal ...
    assert changed(same, turned, bottom) == 0  # ... and nothing else moved


def test_contact_arrows_stay_legible_over_the_force_range():
    assert contact_arrow_length(0.0) == 0.0
    lengths = [contact_arrow_length(f) for f in (0.5, 5.0, 150.0)]
    assert lengths == sorted(lengths) and lengths[0] > 0.005 and lengths[-1] < 0.12  # 1 cm ... 10 cm


def test_status_lines_name_the_error_and_the_counts(env):
    lines = status_lines(env, 0, {"success": 2, "time_out": 1, "drop": 0})
    assert lines[0] == "world 0: sphere_1.0" and any("rotation error" in line for line in lines)
    assert lines[-1] == "successes 2  time-outs 1  drops 0"
    with pytest.raises(ValueError, match="do not exist"):
        VideoRenderer(env, worlds=(5,))
