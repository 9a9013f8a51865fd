"""Offscreen video: frames of a CPU rollout with the object and goal triads, written to a file."""

import numpy as np
import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks import TaxelCfg
from tacbpm_tasks.mdp.quat import quat_from_axis_angle, quat_mul
from tacbpm_tasks.taxel_image import PRESSURE_FULL_N, SHEAR_RGB, taxel_panel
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

    def changed(a, b, cols):
        return (np.abs(a[:, cols].astype(int) - b[:, cols].astype(int)).sum(-1) > 60).sum()

    left, right = slice(0, 160), slice(160, 320)  # the object in the hand on the left, its goal ghost beside it
    assert changed(plain, same, left) > 30 and changed(plain, same, right) > 30  # both triads are drawn
    assert changed(same, turned, right) > 30  # the goal triad turned with the goal ...
    assert changed(same, turned, left) == 0  # ... and nothing else moved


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


def hand_grey(frame):
    """Fraction of a frame's pixels that are the hand's grey (low saturation, not dark)."""
    a = frame.astype(int)
    return float((((a.max(-1) - a.min(-1)) < 25) & (a.mean(-1) > 60)).mean())


def test_the_camera_frames_the_hand_closely_and_the_hand_can_be_made_translucent(env):
    solid = VideoRenderer(env, worlds=(0,), width=320, height=240)
    frame = solid.render(triads=False)
    solid.close()
    assert hand_grey(frame) > 0.09  # the hand (grey) fills a good part of the view (0.06 at the old camera)
    glass = VideoRenderer(env, worlds=(0,), width=320, height=240, hand_alpha=0.15)
    seen_through = glass.render(triads=False)
    glass.close()
    assert hand_grey(seen_through) < 0.5 * hand_grey(frame)  # the blue sky and the object show through it
    with pytest.raises(ValueError, match="hand_alpha"):
        VideoRenderer(env, hand_alpha=1.5)


def grid(rows=10, cols=7):
    return np.zeros((5, rows, cols, 3), np.float32)


def tile(panel, pad, *, cell=6, rows=10, cols=7, columns=5):
    x0, y0 = 4 + (pad % columns) * (cols * cell + 6), (pad // columns) * (rows * cell + 12)
    return panel[y0 : y0 + rows * cell, x0 : x0 + cols * cell].astype(int)


def test_the_taxel_picture_puts_pressure_where_it_is_and_shear_along_its_direction():
    g = grid()
    g[2, 7, 1, 0] = PRESSURE_FULL_N  # pad M, row 7, column 1, full scale
    panel = taxel_panel(g)
    m = tile(panel, 2).sum(-1)
    r, c = np.unravel_index(m.argmax(), m.shape)
    assert (r // 6, c // 6) == (7, 1)
    for pad in (0, 1, 3, 4):  # the unloaded pads are dark
        assert tile(panel, pad).max() < 40
    cyan = np.abs(panel.astype(int) - np.array(SHEAR_RGB)).sum(-1) < 30
    assert not cyan[: 10 * 6].any()  # no load, no shear: no arrow in the grids
    g[2, 7, 1, 2] = 0.8  # the object drags pad M's skin along +columns
    pushed = taxel_panel(g)
    arrow = (np.abs(tile(pushed, 2) - np.array(SHEAR_RGB)).sum(-1) < 30).nonzero()
    assert arrow[1].size > 5 and arrow[1].mean() > (1 + 0.5) * 6 + 6  # right of the centroid (column 1)
    assert abs(arrow[0].mean() - 7.5 * 6) < 4  # along its row
    two = taxel_panel(g, cell=4, columns=2)
    assert two.shape[1] < panel.shape[1] and two.shape[0] > panel.shape[0]
    with pytest.raises(ValueError, match="pads, rows, cols, 3"):
        taxel_panel(np.zeros((5, 10, 7)))


def test_the_video_shows_the_grids_beside_each_world_when_taxels_are_on():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_1.0",), num_envs=2, seed=3, play=True)
    cfg.tactile.taxels = TaxelCfg()
    env = tacbpm_tasks.make_from_cfg(cfg)
    for _ in range(3):
        env.step(env.normalize_joint(env.joint_target))
    renderer = VideoRenderer(env, worlds=(0, 1), width=200, height=240)
    frame = renderer.render()
    renderer.close()
    panel = (frame.shape[1] - 2 * 200) // 2
    assert panel > 40 and frame.shape == (240, 2 * (200 + panel), 3)
    grids = frame[:, 200 : 200 + panel].astype(int)
    pressed = float(env.tactile_taxels[0, ..., 0].sum())
    assert pressed > 0 and (grids.sum(-1) > 300).sum() > 20  # the loaded pads are bright in world 0's panel
    off = VideoRenderer(env, worlds=(0,), width=200, height=240, taxels=False)
    assert off.render().shape == (240, 200, 3)
    off.close()


def test_a_hand_whose_geoms_sit_in_groups_3_and_4_is_drawn_all_the_same(env):
    """Hand files often keep their collision geoms in group 3 or 4, fully transparent; MuJoCo draws groups 0-2."""
    import mujoco

    model = env.scene.solver.mj_model
    saved = model.geom_group.copy(), model.geom_rgba.copy()
    hand = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) != 0 and "object" not in model.geom(g).name]
    try:
        for k, g in enumerate(hand):
            model.geom_group[g] = 3 + k % 2
            if k % 2:
                model.geom_rgba[g, 3] = 0.0  # group 4: hidden colliders
        video = VideoRenderer(env, worlds=(0,), width=320, height=240)
        drawn = hand_grey(video.render(triads=False))
        video.option = mujoco.MjvOption()  # MuJoCo's default groups: what the video drew before
        hidden = hand_grey(video.render(triads=False))
        video.close()
    finally:
        model.geom_group[:], model.geom_rgba[:] = saved
    assert drawn > 0.09 and hidden < 0.3 * drawn


def test_the_browser_viewer_draws_a_hand_whose_file_marks_no_shape_visible():
    import newton

    from tacbpm_tasks.viewer import show_the_hand

    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=2, seed=0)
    model, visible = env.scene.model, int(newton.ShapeFlags.VISIBLE)
    assert show_the_hand(env.scene) == 0  # the default hand's shapes are visible: nothing changes
    flags, bodies = model.shape_flags.numpy(), model.shape_body.numpy()
    objects = {w * env.scene.layout.shapes_per_world + s for w in range(2) for s in env.scene.layout.object_shapes}
    hand = [i for i in range(len(flags)) if bodies[i] >= 0 and i not in objects]
    flags[hand] &= ~visible  # as an MJCF hand with every geom in group 3 imports
    model.shape_flags.assign(flags)
    assert show_the_hand(env.scene) == len(hand)
    after = model.shape_flags.numpy()
    assert all(int(after[i]) & visible for i in hand)
    assert all(int(after[i]) == int(flags[i]) for i in objects)  # the object's shapes untouched
