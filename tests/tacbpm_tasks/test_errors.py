import pytest

import tacbpm_tasks
from tacbpm_tasks import HandSpec


def test_unknown_task_lists_the_registered_ones():
    with pytest.raises(KeyError, match="unknown task 'Spin'.*InHandAnyPose"):
        tacbpm_tasks.make("Spin")


def test_unknown_object_lists_the_catalog():
    with pytest.raises(KeyError, match="unknown object 'donut'"):
        tacbpm_tasks.make("InHandAnyPose", object="donut")


def test_invalid_world_count_and_device():
    with pytest.raises(ValueError, match="scene.num_envs"):
        tacbpm_tasks.make("InHandAnyPose", num_envs=0)
    with pytest.raises(ValueError, match="device"):
        tacbpm_tasks.make("InHandAnyPose", device="cuda:7")
    with pytest.raises(ValueError, match="device"):
        tacbpm_tasks.make("InHandAnyPose", device="tpu")


def test_invalid_config_values_name_the_field():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.sim.substeps = 3
    with pytest.raises(ValueError, match="sim.substeps"):
        cfg.validate()
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward["joy"] = 1.0
    with pytest.raises(ValueError, match="reward.joy"):
        cfg.validate()


def test_hand_spec_needs_five_fingertips_and_existing_names():
    with pytest.raises(ValueError, match="5 bodies"):
        HandSpec(path="robots/tacbpm_hand/hand.xml", joint_names=("a",), fingertip_bodies=("x",))
    spec = tacbpm_tasks.default_hand()
    bad = HandSpec(
        path=spec.path, joint_names=(*spec.joint_names[:-1], "little_tip"), fingertip_bodies=spec.fingertip_bodies
    )
    with pytest.raises(ValueError, match="joint 'little_tip' not found.*index_pip"):
        tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=bad)
    missing = HandSpec(path=spec.path, joint_names=spec.joint_names[:-1], fingertip_bodies=spec.fingertip_bodies)
    with pytest.raises(ValueError, match="not in HandSpec.joint_names: little_dip"):
        tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=missing)
    with pytest.raises(FileNotFoundError, match="hand description not found"):
        tacbpm_tasks.make(
            "InHandAnyPose",
            num_envs=1,
            robot=HandSpec(path="nowhere.xml", joint_names=("a",), fingertip_bodies=tuple("abcde")),
        )
