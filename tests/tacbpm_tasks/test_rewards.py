"""Reward terms configured as a weight or as ``RewardTermCfg(weight, params)``."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks import RewardTermCfg
from tacbpm_tasks.mdp.rewards import REWARD_TERMS, make_reward_terms, reward_term_params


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


def test_a_parameter_that_is_not_a_number_is_refused_by_the_schema():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward["object_rot_dist_inv"] = RewardTermCfg(weight=0.5, params={"eps": "big"})
    with pytest.raises(
        ValueError, match=r"invalid env config: reward\.object_rot_dist_inv\.params\.eps must be a number"
    ):
        cfg.validate()


@pytest.mark.parametrize(
    ("term", "params", "message"),
    [
        (
            "object_rot_dist_inv",
            {"epsilon": 1.0},
            r"object_rot_dist_inv\.params\.epsilon is not a parameter .*\(parameters: eps\)",
        ),
        ("goal_reached", {"bonus": 2.0}, r"goal_reached\.params\.bonus .*\(parameters: none\)"),
    ],
)
def test_an_unknown_parameter_is_refused_at_env_construction(term, params, message):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose")
    cfg.reward[term] = RewardTermCfg(weight=0.5, params=params)
    cfg.validate()  # names are checked where the terms are built
    with pytest.raises(ValueError, match=rf"invalid env config: reward\.{message}"):
        tacbpm_tasks.make_from_cfg(cfg)


def test_the_built_terms_keep_the_config_order_bind_parameters_and_leave_out_weight_zero():
    cfg = tacbpm_tasks.load_env_cfg("AxisRotation")
    cfg.reward = {
        "axis_rot_vel": RewardTermCfg(weight=1.0, params={"clip": 2.0}),
        "table_contact": 0.0,
        "object_drop": -50.0,
    }
    funcs = make_reward_terms(cfg.reward_terms())
    assert list(funcs) == ["axis_rot_vel", "object_drop"]
    rot, drop = funcs["axis_rot_vel"], funcs["object_drop"]
    assert rot.func is REWARD_TERMS["axis_rot_vel"] and rot.keywords == {"clip": 2.0}
    assert drop.func is REWARD_TERMS["object_drop"] and drop.keywords == {}


def test_term_parameters_are_the_functions_keyword_arguments():
    assert reward_term_params("object_rot_dist_inv") == {"eps": 0.1}
    assert reward_term_params("axis_rot_vel") == {"clip": 3.0}
    assert reward_term_params("table_contact") == {"threshold": 0.5}
    assert all(
        reward_term_params(n) == {}
        for n in REWARD_TERMS
        if n not in ("object_rot_dist_inv", "axis_rot_vel", "table_contact")
    )
