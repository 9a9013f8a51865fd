import subprocess
import sys

import pytest
import yaml

import tacbpm_tasks
from tacbpm_tasks.assets import tacbpm_hand_constants as hc


@pytest.mark.parametrize("tool", ["make_hand.py", "make_objects.py", "make_arm_hand.py"])
def test_generator_reproduces_the_committed_assets(repo_root, tool):
    run = subprocess.run([sys.executable, f"tools/{tool}", "--check"], cwd=repo_root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_constants_match_the_generated_hand(repo_root):
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(repo_root / hc.MJCF_PATH))
    joints = [model.joint(i).name for i in range(model.njnt)]
    assert tuple(joints) == hc.JOINT_NAMES  # file order = action order = Newton DOF order
    assert len(hc.JOINT_NAMES) == 22
    for body in hc.FINGERTIP_BODIES:
        assert model.body(body).id >= 0
    for pad, body in zip(hc.PAD_SHAPES, hc.FINGERTIP_BODIES, strict=True):
        assert model.body(int(model.geom(pad).bodyid[0])).name == body
    facts = yaml.safe_load((repo_root / "robots/tacbpm_hand/hand_facts.yaml").read_text())
    nominal = {}
    for spec in facts["fingers"].values():
        if "cmc" in spec:
            nominal[spec["cmc"]["name"]] = spec["cmc"]["nominal"]
        for group in spec["joints"]:
            for j in group:
                nominal[j[0]] = j[5]
    assert tuple(nominal[j] for j in hc.JOINT_NAMES) == pytest.approx(hc.NOMINAL_Q)
    for name, lo, hi in zip(joints, model.jnt_range[:, 0], model.jnt_range[:, 1], strict=True):
        assert lo < nominal[name] < hi or lo == nominal[name], name


def test_layout_of_the_hand_follows_the_sharpawave_table():
    fingers = [j.split("_")[0] for j in hc.JOINT_NAMES]
    assert {f: fingers.count(f) for f in dict.fromkeys(fingers)} == {
        "thumb": 5,
        "index": 4,
        "middle": 4,
        "ring": 4,
        "little": 5,
    }


def test_catalog_lists_every_object_of_the_papers_tables():
    names = set(tacbpm_tasks.list_objects())
    paper = {f"sphere_{s / 10:.1f}" for s in range(3, 13)} | {
        "block_01",
        "block_03",
        "block_05",
        "block_08",
        "block_14",
        "bottle_01",
        "bottle_02",
        "bottle_03",
        "box_01",
        "switch_01",
        "trash_can_01",
        "trash_can_02",
        "strawberry",
        "fruit_02",
        "corner_block",
        "multiface",
        "rubber_hammer",
        "small_hammer",
        "blue_brush",
        "staples_marker",
        "mallet_hammer",
    }
    assert paper <= names
    sphere = tacbpm_tasks.get_object("sphere_0.5")
    assert sphere.parts[0]["radius"] == pytest.approx(0.02)  # 8 cm nominal diameter x 0.5
    assert sphere.longest_side == pytest.approx(0.04)
    corner = tacbpm_tasks.get_object("corner_block")
    assert len(corner.parts) == 2  # non-convex: shipped as its convex decomposition
    assert set(tacbpm_tasks.list_objects("arm_hand")) >= {"rubber_hammer", "staples_marker"}


def test_unknown_object_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown object 'sphere_9'.*block_03"):
        tacbpm_tasks.get_object("sphere_9")


def test_arm_follows_the_published_panda_kinematics(repo_root):
    """At q = 0 the Panda's flange is 0.088 m forward and 0.926 m up, pointing down (Franka's DH table)."""
    import mujoco
    import numpy as np

    from tacbpm_tasks.assets import tacbpm_arm_hand_constants as ac

    model = mujoco.MjModel.from_xml_path(str(repo_root / ac.MJCF_PATH))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    flange = data.body("flange")
    assert flange.xpos == pytest.approx([0.088, 0.0, 0.926], abs=1e-6)
    assert flange.xmat.reshape(3, 3)[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-6)
    joints = {model.joint(i).name for i in range(model.njnt)}
    assert set(ac.JOINT_NAMES) == joints  # every joint of the file is actuated, hand and arm
    for name, home in zip(ac.ARM_JOINT_NAMES, ac.ARM_HOME_Q, strict=True):
        lo, hi = model.joint(name).range
        assert lo < home < hi, name
    # home: palm about 0.3 m above the base (the table top), fingers pointing down
    for name, home in zip(ac.ARM_JOINT_NAMES, ac.ARM_HOME_Q, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = home
    mujoco.mj_forward(model, data)
    palm = data.body("palm")
    assert 0.2 < palm.xpos[2] < 0.4 and 0.45 < palm.xpos[0] < 0.7
    assert np.dot(palm.xmat.reshape(3, 3)[:, 0], [0.0, 0.0, -1.0]) > 0.99
