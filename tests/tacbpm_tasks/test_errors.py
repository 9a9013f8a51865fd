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


@pytest.mark.parametrize("weight", [1.0, 0.0])
def test_an_unknown_reward_term_is_named_with_the_known_ones_at_env_construction(weight):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward["joy"] = weight  # a disabled term is checked too: a typo is never silently dropped
    cfg.validate()  # the config is schema only: it knows no reward functions
    known = r"object_rot_dist_inv, object_rot_progress, goal_reached, .*, table_contact"
    with pytest.raises(ValueError, match=rf"invalid env config: reward\.joy is not a reward term \({known}\)"):
        tacbpm_tasks.make_from_cfg(cfg)  # refused before any simulation work


def test_hand_spec_needs_five_fingertips_and_existing_names():
    with pytest.raises(ValueError, match="5 bodies"):
        HandSpec(path="robots/tacbpm_hand/hand.xml", joint_names=("a",), fingertip_bodies=("x",))
    spec = tacbpm_tasks.default_hand()
    bad = HandSpec(
        path=spec.path, joint_names=(*spec.joint_names[:-1], "little_tip"), fingertip_bodies=spec.fingertip_bodies
    )
    with pytest.raises(ValueError, match="HandSpec.joint_names: joint 'little_tip' not found.*index_pip"):
        tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=bad)
    missing = HandSpec(path=spec.path, joint_names=spec.joint_names[:-1], fingertip_bodies=spec.fingertip_bodies)
    with pytest.warns(UserWarning, match="joints little_dip have no motor in HandSpec.joint_names and nothing couples"):
        env = tacbpm_tasks.make("InHandAnyPose", num_envs=1, robot=missing)  # passive, said (was: refused)
    assert env.num_actions == 21
    with pytest.raises(FileNotFoundError, match="hand description not found"):
        tacbpm_tasks.make(
            "InHandAnyPose",
            num_envs=1,
            robot=HandSpec(path="nowhere.xml", joint_names=("a",), fingertip_bodies=tuple("abcde")),
        )


def test_a_built_in_task_refuses_settings_of_another_tasks_section():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.grasp.goal_tolerance = 0.1
    with pytest.raises(ValueError, match=r"grasp\.goal_tolerance is read by GraspAnyPose only"):
        cfg.validate()
    cfg = tacbpm_tasks.load_env_cfg("GraspAnyPose")
    cfg.command.fixed_command = 2
    with pytest.raises(ValueError, match=r"command\.fixed_command is read by AxisRotation only"):
        cfg.validate()
    cfg = tacbpm_tasks.load_env_cfg("AxisRotation", play=True)  # its own section, the curriculum switched off
    cfg.command.fixed_command = 2
    cfg.validate()


def test_saved_configs_drop_the_sections_of_other_tasks():
    saved = {"task": "InHandAnyPose", "grasp": {"goal_tolerance": 0.1}, "command": {"fixed_command": 3}}
    upgraded = tacbpm_tasks.upgrade_env_dict(saved)
    assert "grasp" not in upgraded and "command" not in upgraded and saved["grasp"] == {"goal_tolerance": 0.1}
    kept = tacbpm_tasks.upgrade_env_dict({"task": "GraspAnyPose", "grasp": {"goal_tolerance": 0.1}})
    assert kept["grasp"] == {"goal_tolerance": 0.1}
    old = tacbpm_tasks.upgrade_env_dict({"task": "InHandAnyPose", "grasp": {"continue_after_success": False}})
    assert old["termination"]["continue_after_success"] is False and "grasp" not in old
    own = tacbpm_tasks.upgrade_env_dict({"task": "MyTask", "command": {"fixed_command": 1}})
    assert own["command"] == {"fixed_command": 1}  # a user's task may read any section
