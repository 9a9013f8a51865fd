"""Your own hand: the 16-DoF test hand (mesh fingertips, no pad shapes, a palm body that is not palm-up, its own
joint names) passes the checks the default hand does."""

import dataclasses
import math

import pytest
import torch

import tacbpm_tasks

SPEC_FILE = "robots/leap16_hand/hand.yaml"
HOLD_STEPS = 40  # 2 s at 20 Hz


@pytest.fixture(scope="module")
def spec(repo_root):
    return tacbpm_tasks.load_hand_spec(repo_root / SPEC_FILE)


def test_it_builds_palm_up_with_its_own_sizes(spec):
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.6", num_envs=2, robot=spec, play=True)
    assert env.num_actions == 16 and env.get_observations()["student"].shape == (2, 3 * (16 + 16 + 5 + 15))
    assert torch.allclose(env.palm_pos[0], torch.tensor([0.0, 0.0, spec.mount_height]), atol=1e-5)
    assert torch.allclose(env.palm_quat[0].abs(), torch.tensor([0.0, 0.0, 0.0, 1.0]), atol=1e-5)  # palm up
    # the file's frames notwithstanding, the four fingertips (curled round the sphere of the cached grasp) lie
    # ahead of the palm (+x of the palm frame) and on its inner side (+z: out of the palm)
    tips = env.fingertip_pos[0, 1:]
    assert (tips[:, 0] > 0.015).all() and (tips[:, 2] > 0.0).all(), tips
    # pad frames at the distal end of each mesh fingertip (there are no pad shapes)
    offsets = env.scene.hand_layout.pad_offsets
    assert all(o[0] == pytest.approx(0.025, abs=0.01) and o[3:] == (0.0, 0.0, 0.0, 1.0) for o in offsets)


def test_the_palm_frame_is_proposed_from_the_fingertips_and_a_wrong_one_is_refused(spec):
    proposed = tacbpm_tasks.propose_palm_frame(spec)
    dot = abs(sum(a * b for a, b in zip(proposed[3:], spec.palm_frame[3:], strict=True)))
    assert 2 * math.degrees(math.acos(min(dot, 1.0))) < 2.0  # within 2 degrees of the committed frame
    wrong = dataclasses.replace(spec, palm_frame=(0, 0, 0, 0, 0, 0, 1))  # the palm body's own frame
    with pytest.raises(ValueError, match="does not point towards the fingers"):
        tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=wrong)


def test_it_holds_a_sphere_from_its_own_grasp_cache_and_its_pads_feel_it(spec, capsys):
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.6", num_envs=16, seed=2, robot=spec, play=True)
    assert int(env.grasp_table.count[0]) >= 16  # robots/leap16_hand/grasps/hand-<key>/sphere_0.6.npz (tacbpm-grasps)
    dropped = torch.zeros(16, dtype=torch.bool)
    touching = torch.zeros(16, 5, dtype=torch.bool)
    for _ in range(HOLD_STEPS):
        *_, extras = env.step(env.normalize_joint(env.joint_target))
        dropped |= extras["drop"] | extras["nonfinite"]
        forces, points = env.tactile
        touching |= forces > 0
        assert (points[forces == 0] == 0).all()  # no contact: no position
    held = 1.0 - dropped.float().mean().item()
    with capsys.disabled():
        print(f"\nleap16_hand holds sphere_0.6 for 2 s in {held:.2f} of 16 attempts")
    assert held >= 0.75
    assert (touching[~dropped].sum(-1) >= 2).all()  # at least two pads report the held sphere


def test_a_teacher_trains_on_it_on_cpu(repo_root, tmp_path):
    from tacbpm.checkpoints import latest_checkpoint
    from tacbpm.cli import train

    argv = ["--robot", str(repo_root / SPEC_FILE), "--object", "sphere_0.6", "--num-envs", "4", "--device", "cpu"]
    argv += ["--max-iterations", "2", "--agent.num-steps-per-env", "4", "--no-progress", "--log-root", str(tmp_path)]
    assert train.main(argv) == 0
    (run,) = (tmp_path / "InHandAnyPose").iterdir()
    ckpt = torch.load(latest_checkpoint(run), weights_only=False)
    assert ckpt["signature"]["num_actions"] == 16 and ckpt["signature"]["obs_dims"]["student"] == 156
    assert ckpt["config"]["env"]["scene"]["robot"]["palm_body"] == "palm_link"


def test_two_hand_files_in_one_folder_get_two_caches_and_an_edit_retires_the_old_one(repo_root, tmp_path):
    """Was: ``grasps/<object>.npz`` beside the file, checked by joint names alone, so two hand files in one
    folder (or a file edited after its grasps were made) silently shared one cache."""
    import shutil

    from tacbpm_tasks.mdp.grasps import grasp_path, hand_key

    folder = tmp_path / "hands"
    shutil.copytree(repo_root / "robots" / "leap16_hand", folder, ignore=shutil.ignore_patterns("grasps"))
    shutil.copy(folder / "hand.xml", folder / "hand2.xml")
    one = tacbpm_tasks.load_hand_spec(folder / "hand.yaml")
    two = dataclasses.replace(one, path=str(folder / "hand2.xml"))
    assert grasp_path("sphere_0.6", one) != grasp_path("sphere_0.6", two)
    assert grasp_path("sphere_0.6", one).parent.parent == folder / "grasps"
    key = hand_key(one)
    assert hand_key(tacbpm_tasks.load_hand_spec(repo_root / SPEC_FILE)) == key  # the content, not the place
    (folder / "meshes" / "if_dist.obj").write_text((folder / "meshes" / "if_dist.obj").read_text() + "\n# edited\n")
    assert hand_key(one) != key  # a mesh the file names changed
    moved = dataclasses.replace(one, palm_frame=(0.0, 0.0, 0.01, -0.5, -0.5, 0.5, 0.5))
    assert hand_key(moved) != hand_key(one)
    assert tacbpm_tasks.make("InHandAnyPose", object="sphere_0.6", num_envs=2, robot=two).grasp_table.count[0] == 0
