"""Nothing non-finite reaches a hand (issue 43): configs are refused while parsing, before any environment is built.

A NaN reward weight used to switch its term off for the whole run, an infinite taxel pitch passed ``> 0``, a
negative wall-time limit gave a "successful" run without a checkpoint, ``--distill.save-interval 0`` crashed
after the environment was built, and ``tacbpm-distill --task Foo`` was ignored (the run folder said Foo).
"""

import math
import re

import pytest
import torch
from test_failures import one_line_error  # beside this file

import tacbpm_tasks
from tacbpm.algorithms.distillation import DistillCfg
from tacbpm.cli import distill as distill_cli
from tacbpm.cli import train as train_cli
from tacbpm.config import AgentCfg
from tacbpm.config_io import to_plain
from tacbpm_tasks import RewardTermCfg, TaxelCfg


@pytest.fixture
def no_env(monkeypatch):
    """Any environment build fails the test: the errors must come before it."""

    def refuse(*_args, **_kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(tacbpm_tasks, "make_from_cfg", refuse)


@pytest.fixture
def teacher(tmp_path):
    """A checkpoint that parses as an InHandAnyPose sphere teacher (the distill CLI reads its env config)."""
    env = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=4, device="cpu")
    path = tmp_path / "teacher.pt"
    header = {"iter": 1, "signature": {}, "obs_groups": {}, "actor_cfg": {}, "actor_state_dict": {}}
    torch.save({"kind": "ppo", "config": {"env": to_plain(env)}, **header}, path)
    return path


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (lambda c: c.reward.update(goal_reached=math.nan), "reward.goal_reached "),
        (lambda c: c.reward.update(object_drop=RewardTermCfg(weight=-math.inf)), "reward.object_drop.weight "),
        (
            lambda c: c.reward.update(object_rot_dist_inv=RewardTermCfg(weight=0.5, params={"eps": math.nan})),
            "reward.object_rot_dist_inv.params.eps ",
        ),
        (lambda c: setattr(c.tactile, "taxels", TaxelCfg(pitch=math.inf)), "tactile.taxels.pitch "),
        (lambda c: setattr(c.randomization, "object_mass", (1.0, math.nan)), "randomization.object_mass[1] "),
        (lambda c: setattr(c.sim, "tolerance", math.nan), "sim.tolerance "),
        (lambda c: setattr(c.termination, "max_distance", math.inf), "termination.max_distance "),
    ],
)
def test_every_float_of_the_env_config_must_be_finite(change, key):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", num_envs=2, device="cpu")
    cfg.validate()
    change(cfg)
    with pytest.raises(ValueError, match=re.escape(f"invalid env config: {key}")):
        cfg.validate()


@pytest.mark.parametrize(
    ("field", "value", "key"),
    [
        ("learning_rate", math.nan, "agent.learning_rate must be a finite number"),
        ("entropy_coef", math.inf, "agent.entropy_coef must be a finite number"),
        ("max_wall_time", math.inf, "agent.max_wall_time must be a finite number"),
        ("max_wall_time", -5.0, "agent.max_wall_time must be >= 0"),
    ],
)
def test_agent_config_refuses_non_finite_values_and_a_negative_wall_time(field, value, key):
    with pytest.raises(ValueError, match=key):
        AgentCfg(**{field: value}).validate(num_envs=8)


def test_the_generic_check_names_nested_fields():
    from tacbpm_tasks import check_finite

    cfg = DistillCfg()
    check_finite(cfg, "distill", what="distillation")
    cfg.latent.log_std_max = math.inf
    with pytest.raises(ValueError, match=r"invalid distillation config: distill\.latent\.log_std_max .*\(got inf\)"):
        check_finite(cfg, "distill", what="distillation")


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--env.reward.goal-reached", "nan"], "reward.goal_reached"),
        (["env.tactile.taxels:taxel-cfg", "--env.tactile.taxels.pitch", "inf"], "tactile.taxels.pitch"),
        (["--agent.max-wall-time", "-5"], "agent.max_wall_time"),
        (["--agent.save-interval", "0"], "agent.save_interval"),
    ],
)
def test_train_refuses_nonsense_numbers_before_the_env_build(tmp_path, capsys, no_env, flags, needle):
    root = tmp_path / "runs"
    assert train_cli.main(["--device", "cpu", "--num-envs", "4", "--log-root", str(root), *flags]) == 2
    one_line_error(capsys, "tacbpm-train: error: ", needle)
    assert not root.exists()


@pytest.mark.parametrize(
    ("flags", "needles"),
    [
        (["--distill.save-interval", "0"], ["distill.save_interval must be >= 1"]),
        (["--distill.max-wall-time", "-1"], ["distill.max_wall_time must be >= 0"]),
        (["--distill.beta-end", "nan"], ["distill.beta_end must be a finite number"]),
        (["--task", "Foo"], ["--task Foo", "InHandAnyPose", "AxisRotation", "GraspAnyPose"]),
        (["--task", "AxisRotation"], ["--task AxisRotation", "InHandAnyPose"]),
    ],
)
def test_distill_refuses_bad_settings_before_the_env_build(tmp_path, capsys, no_env, teacher, flags, needles):
    root = tmp_path / "runs"
    assert distill_cli.main(["--teachers", str(teacher), *flags, "--log-root", str(root)]) == 2
    one_line_error(capsys, "tacbpm-distill: error: ", *needles)
    assert not root.exists()


def test_distill_refuses_an_unknown_task_before_reading_teachers(capsys):
    assert distill_cli.main(["--task", "Foo"]) == 2  # was: "--teachers is required", then the task was ignored
    one_line_error(capsys, "--task Foo", "AxisRotation, GraspAnyPose, InHandAnyPose")
