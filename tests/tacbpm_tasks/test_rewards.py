"""Reward terms configured as a weight or as ``RewardTermCfg(weight, params)``."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks import RewardTermCfg
from tacbpm_tasks.mdp.rewards import REWARD_TERMS, reward_term_params


def test_a_term_parameter_changes_the_term_value():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", num_envs=2)
    cfg.reward = {"object_rot_dist_inv": RewardTermCfg(weight=2.0, params={"eps": 1.0})}
    env = tacbpm_tasks.make_from_cfg(cfg)
    _, rew, _, extras = env.step(env.normalize_joint(env.joint_target).clone())
    rot_err = extras["rot_err"]
    assert torch.allclose(rew, 2.0 / (rot_err + 1.0))
    assert not torch.allclose(rew, 2.0 / (rot_err + 0.1))  # the function's default eps is not what ran


def test_plain_weights_and_weights_with_params_mix():
    cfg = tacbpm_tasks.load_env_cfg("AxisRotation")
    cfg.reward["axis_rot_vel"] = RewardTermCfg(weight=1.0, params={"clip": 2.0})
    cfg.reward["table_contact"] = RewardTermCfg(weight=0.0)
    cfg.validate()
    terms = cfg.reward_terms()
    assert terms["axis_rot_vel"].params == {"clip": 2.0} and terms["object_drop"] == RewardTermCfg(weight=-50.0)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"epsilon": 1.0}, r"reward\.object_rot_dist_inv\.params\.epsilon is not a parameter .*\(parameters: eps\)"),
        ({"eps": "big"}, r"reward\.object_rot_dist_inv\.params\.eps must be a number"),
    ],
)
def test_an_unknown_or_bad_parameter_is_refused(params, message):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward["object_rot_dist_inv"] = RewardTermCfg(weight=0.5, params=params)
    with pytest.raises(ValueError, match=message):
        cfg.validate()


def test_a_parameter_of_a_term_without_parameters_is_refused():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward["goal_reached"] = RewardTermCfg(weight=50.0, params={"bonus": 2.0})
    with pytest.raises(ValueError, match=r"reward\.goal_reached\.params\.bonus .*\(parameters: none\)"):
        cfg.validate()


def test_term_parameters_are_the_functions_keyword_arguments():
    assert reward_term_params("object_rot_dist_inv") == {"eps": 0.1}
    assert reward_term_params("axis_rot_vel") == {"clip": 3.0}
    assert reward_term_params("table_contact") == {"threshold": 0.5}
    assert all(
        reward_term_params(n) == {}
        for n in REWARD_TERMS
        if n not in ("object_rot_dist_inv", "axis_rot_vel", "table_contact")
    )
