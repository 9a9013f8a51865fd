"""Your own hand: the 16-DoF test hand (mesh fingertips, no pad shapes, a palm body that is not palm-up, its own
joint names) passes the checks the default hand does; two hands with joints no motor drives (a tendon-coupled MJCF,
a URDF with mimic joints) keep those joints passive through every stage."""

import dataclasses
import math
import warnings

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
    assert held >= 0.9  # tacbpm-grasps keeps a cache only if it holds from the task's reset in >= 0.9
    assert (touching[~dropped].sum(-1) >= 2).all()  # at least two pads report the held sphere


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


PASSIVE_HANDS = {"coupled_hand": "tendon equality", "mimic_hand": "mimic"}
"""Test hands whose distal finger joints have no motor (tools/make_hand.py), and what couples them."""
DIPS = ("if_dip", "mf_dip", "rf_dip", "pf_dip")


@pytest.mark.parametrize("hand", PASSIVE_HANDS)
def test_joints_without_a_motor_stay_passive_follow_their_coupling_and_the_hand_holds(repo_root, hand, capsys):
    """Was: ``the hand file has joints not in HandSpec.joint_names`` for every tendon-coupled or mimic joint."""
    spec = tacbpm_tasks.load_hand_spec(repo_root / "robots" / hand / "hand.yaml")
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.6", num_envs=16, seed=2, robot=spec, play=True)
    obs = env.get_observations()
    assert env.num_actions == 12 and obs["student"].shape == (16, 3 * (2 * 12 + 20))
    passive = env.scene.hand_layout.passive
    assert passive.names == DIPS and set(passive.coupled_by) == {PASSIVE_HANDS[hand]}
    assert obs["privileged"].shape[-1] == 13 + 3 + 35 + len(DIPS)  # the teacher sees the passive joints
    pips = env.hand_coords[[spec.joint_names.index(n.replace("dip", "pip")) for n in DIPS]]
    assert int(env.grasp_table.count[0]) >= 16  # robots/<hand>/grasps/hand-<key>/sphere_0.6.npz (tacbpm-grasps)
    sc = env.scene
    assert torch.allclose(sc.joint_q[:, env.passive_coords], sc.joint_q[:, pips], atol=0.05)  # started coupled
    dropped, gap = torch.zeros(16, dtype=torch.bool), 0.0
    for _ in range(HOLD_STEPS):
        *_, extras = env.step(env.normalize_joint(env.joint_target))
        dropped |= extras["drop"] | extras["nonfinite"]
        gap = max(gap, (sc.joint_q[:, env.passive_coords] - sc.joint_q[:, pips]).abs().max().item())
    held = 1.0 - dropped.float().mean().item()
    with capsys.disabled():
        print(f"\n{hand} holds sphere_0.6 for 2 s in {held:.2f} of 16 attempts; |dip - pip| <= {gap:.3f} rad")
    assert held >= 0.9
    assert gap < 0.05  # each distal joint follows its middle joint (dip = pip in both files)


def test_passive_joints_named_wrong_or_twice_are_errors_and_an_uncoupled_one_warns(repo_root):
    spec = tacbpm_tasks.load_hand_spec(repo_root / "robots" / "coupled_hand" / "hand.yaml")
    kw = {"object": "sphere_0.6", "num_envs": 1}
    with pytest.raises(ValueError, match=r"HandSpec.joint_names: joint 'if_dap' not found .*correct the name"):
        names = tuple(n.replace("if_pip", "if_dap") for n in spec.joint_names)
        tacbpm_tasks.make("InHandAnyPose", robot=dataclasses.replace(spec, joint_names=names), **kw)
    with pytest.raises(ValueError, match=r"HandSpec.passive_joints: joint 'th_tip' not found"):
        tacbpm_tasks.make("InHandAnyPose", robot=dataclasses.replace(spec, passive_joints=("th_tip",)), **kw)
    with pytest.raises(ValueError, match="in both joint_names and passive_joints"):
        dataclasses.replace(spec, passive_joints=("th_ip",))
    drop = spec.joint_names.index("th_ip")  # th_ip: no motor, nothing couples it
    loose = dataclasses.replace(
        spec, joint_names=spec.joint_names[:drop] + spec.joint_names[drop + 1 :],
        nominal_q=spec.nominal_q[:drop] + spec.nominal_q[drop + 1 :],
    )  # fmt: skip
    with pytest.warns(UserWarning, match=r"th_ip have no motor .* nothing couples them"):
        env = tacbpm_tasks.make("InHandAnyPose", robot=loose, **kw)
    assert env.num_actions == 11 and env.scene.hand_layout.passive.coupled_by[0] == "free"
    meant = dataclasses.replace(loose, passive_joints=("th_ip",))
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*nothing couples them")
        env = tacbpm_tasks.make("InHandAnyPose", robot=meant, **kw)
    assert env.scene.hand_layout.passive.names[0] == "th_ip"


@pytest.mark.parametrize("hand", PASSIVE_HANDS)
def test_a_teacher_trains_distills_exports_and_evaluates_on_a_hand_with_passive_joints(repo_root, tmp_path, hand):
    """The product path on CPU: 2-iteration teacher -> 2-iteration prior -> ONNX -> tacbpm-eval."""
    from tacbpm.checkpoints import latest_checkpoint
    from tacbpm.cli import distill, export, train
    from tacbpm.cli import eval as eval_cli
    from tacbpm.deploy.export import read_metadata

    common = ["--num-envs", "4", "--max-iterations", "2", "--no-progress", "--log-root", str(tmp_path)]
    robot = str(repo_root / "robots" / hand / "hand.yaml")
    assert train.main(["--robot", robot, "--object", "sphere_0.6", "--agent.num-steps-per-env", "4", *common]) == 0
    (run,) = (tmp_path / "InHandAnyPose").iterdir()
    ckpt = torch.load(latest_checkpoint(run), weights_only=False)
    assert ckpt["signature"]["num_actions"] == 12 and ckpt["signature"]["obs_dims"]["student"] == 132
    assert distill.main(["--teachers", str(run), "--distill.num-steps-per-env", "4", *common, "--name", "prior"]) == 0
    (prior,) = (tmp_path / "InHandAnyPose").glob("*_prior/prior.pt")
    out = tmp_path / "policy.onnx"
    assert export.main(["--checkpoint", str(prior), "--out", str(out)]) == 0
    assert read_metadata(out)["joint_names"] == list(tacbpm_tasks.load_hand_spec(robot).joint_names)  # motors only
    argv = ["--checkpoint", str(latest_checkpoint(run)), "--objects", "sphere_0.6", "--episodes", "2"]
    assert eval_cli.main([*argv, "--num-envs", "2", "--out", str(tmp_path / "results"), "--name", hand]) == 0
    assert (tmp_path / "results" / f"{hand}.md").is_file()


def test_the_proposed_palm_frame_sits_on_the_palm_surface_not_at_the_wrist(repo_root, tmp_path):
    """Was: the palm body's origin, for a vendor hand the wrist axis centimetres behind the palm the object touches."""
    import shutil

    shutil.copytree(repo_root / "robots" / "coupled_hand", tmp_path / "hand", ignore=shutil.ignore_patterns("grasps"))
    xml = tmp_path / "hand" / "hand.xml"
    xml.write_text(
        xml.read_text().replace(
            'name="palm_geom" type="box" pos="0 0 -0.012"', 'name="palm_geom" type="box" pos="0.01 0 -0.052"'
        )
    )
    spec = tacbpm_tasks.load_hand_spec(tmp_path / "hand" / "hand.yaml")  # palm body origin 4 cm above the palm
    frame = tacbpm_tasks.propose_palm_frame(spec)
    assert frame[:3] == pytest.approx((0.01, 0.0, -0.04), abs=1e-4)  # the top face's centre
    mounted = tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=dataclasses.replace(spec, palm_frame=frame))
    top = mounted.scene.body_q[0, mounted.scene.hand_layout.palm_body, 2] - 0.04
    assert float(top) == pytest.approx(spec.mount_height, abs=1e-4)  # that surface, not the body, at the mount


def test_a_motor_that_pulls_a_tendon_is_warned_about(repo_root, tmp_path):
    """The actions are joint targets: a file's tendon actuator would sit at control 0 unseen."""
    import newton

    from tacbpm_tasks.assets.hand import _warn_tendon_motors

    text = (repo_root / "robots" / "coupled_hand" / "hand.xml").read_text()
    xml = tmp_path / "hand.xml"
    xml.write_text(
        text.replace("  </actuator>", '    <position name="if_curl" tendon="if_dip_coupling" kp="1"/>\n  </actuator>')
    )
    for file, warned in ((repo_root / "robots" / "coupled_hand" / "hand.xml", False), (xml, True)):
        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.add_mjcf(str(file), floating=False)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _warn_tendon_motors(builder)
        assert any("if_curl drive tendons" in str(w.message) for w in caught) == warned
