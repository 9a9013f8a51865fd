from types import SimpleNamespace

import pytest

from tacbpm.config import AgentCfg, ppo_train_dict
from tacbpm.runners.variants import VARIANTS

# what ppo_train_dict reads from an environment
FAKE_ENV = SimpleNamespace(num_envs=8, num_actions=22, obs_layout={"student": {"q": slice(0, 66), "u": slice(66, 132)}})


def test_paper_minibatch_size_maps_onto_rsl_rl_minibatch_count():
    agent = AgentCfg(num_steps_per_env=8, mini_batch_size=32768)
    assert agent.resolved_mini_batches(8192) == 2  # 8192 envs x 8 steps = 65536 samples
    assert ppo_train_dict(agent, FAKE_ENV, num_envs=8192)["algorithm"]["num_mini_batches"] == 2
    agent.validate(8192)
    # an eight-teacher partition of 1024 worlds keeps the minibatch count valid
    assert AgentCfg(num_mini_batches=4).resolved_mini_batches(1024) == 4


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("mini_batch_size", 10_000, "agent.mini_batch_size .* larger than the batch"),
        ("mini_batch_size", 48, "agent.mini_batch_size .* must divide"),
        ("num_mini_batches", 0, "agent.num_mini_batches"),
        ("num_mini_batches", 1000, "agent.num_mini_batches"),
        ("learning_rate", -1.0, "agent.learning_rate"),
        ("gamma", 1.5, "agent.gamma"),
        ("actor_hidden_dims", (), "agent.actor_hidden_dims"),
    ],
)
def test_impossible_values_name_the_key(field, value, message):
    agent = AgentCfg(**{field: value})
    with pytest.raises(ValueError, match=message):
        agent.validate(num_envs=8)  # 8 envs x 16 steps = 128 samples


def test_train_dict_passes_classes_not_strings():
    d = ppo_train_dict(AgentCfg(), FAKE_ENV)
    assert callable(d["algorithm"]["class_name"]) and callable(d["actor"]["class_name"])
    assert d["actor"]["hidden_dims"] == [512, 256, 128]
    assert d["obs_groups"] == {"actor": ["student", "goal", "privileged"], "critic": ["critic"]}
    assert d["actor"]["offset_slice"] == (110, 132)  # the newest previous-target frame of the student state
    assert "offset_slice" not in ppo_train_dict(AgentCfg(actor_class="mlp"), FAKE_ENV)["actor"]


def test_every_shipped_preset_parses():
    from tacbpm.algorithms.distillation import DistillCfg
    from tacbpm.cli.train import parse_args
    from tacbpm.config_io import PRESETS, apply_overrides, read_preset

    presets = sorted(PRESETS.glob("*.yaml"))
    assert len(presets) >= 7
    for preset in presets:
        if preset.name.startswith("distill"):  # tacbpm-distill presets (need teachers to build the env)
            distill = apply_overrides(DistillCfg(), read_preset(preset.stem)["distill"], what=str(preset))
            distill.validate(8192)
            assert distill.mini_batch_size == 32768
            continue
        args = parse_args(["--preset", preset.stem])  # by name, as a user of the installed package types it
        assert args.env.scene.num_envs >= 8192, preset  # GPU-scale presets
        if preset.stem == "axis_rotation":
            assert args.task == "AxisRotation" and args.env.randomization.object_mass == (0.8, 1.2)


def test_a_preset_on_a_base_gets_the_base_blocks_and_null_removes_a_key(tmp_path, monkeypatch):
    from tacbpm.cli.train import parse_args
    from tacbpm.config_io import read_preset

    axis, downstream = read_preset("axis_rotation"), read_preset("downstream_paper")
    assert axis["agent"] == downstream["agent"] and axis["task"] == "AxisRotation"  # the agent block, not copied
    teachers = read_preset("teachers_spheres")
    assert "object" not in teachers and teachers["agent"]["reward_scale"] == 0.01  # the recipe's, from the base
    assert teachers["agent"]["max_env_steps"] == 262144000 and teachers["env"]["sim"]["njmax"] == 256
    from tacbpm import memory

    monkeypatch.setattr(memory, "available_host_mib", lambda: None)  # parsed on the CPU, whatever its memory
    args = parse_args(["--preset", "teachers_spheres"])
    assert len(args.env.scene.objects) == 8 and args.env.scene.num_envs == 32768
    (tmp_path / "a.yaml").write_text("base: " + str(tmp_path / "b.yaml") + "\n")
    (tmp_path / "b.yaml").write_text("base: " + str(tmp_path / "a.yaml") + "\n")
    with pytest.raises(ValueError, match="cycle"):
        read_preset(str(tmp_path / "a.yaml"))


def _check_overrides(obj, tree, path):
    for key, value in tree.items():
        if isinstance(value, dict) and not isinstance(obj, dict):
            _check_overrides(getattr(obj, key), value, f"{path}.{key}")
        else:
            got = obj[key] if isinstance(obj, dict) else getattr(obj, key)
            assert got == value, f"{path}.{key} is {got!r}, the variant says {value!r}"


def test_every_teacher_ab_variant_parses(repo_root, tmp_path):
    """tools/ab_teacher.py merges each variant into its base preset: every one must be a valid run config."""
    import yaml

    from tacbpm.cli.train import parse_args
    from tacbpm.config_io import deep_merge, read_preset

    spec = yaml.safe_load((repo_root / "cfg" / "ab" / "teachers.yaml").read_text())
    base = read_preset(spec["preset"])
    for name, overrides in spec["variants"].items():
        merged = tmp_path / f"{name}.yaml"
        merged.write_text(yaml.safe_dump(deep_merge(base, overrides or {})))
        args = parse_args(["--preset", str(merged), "--object", spec["object"]])
        _check_overrides(args, overrides or {}, name)  # every override reached the resolved config
    assert "recipe" in spec["variants"] and spec["variants"]["recipe"] in ({}, None)


def test_preset_with_unknown_key_is_rejected(tmp_path):
    from tacbpm.cli.train import parse_args

    bad = tmp_path / "bad.yaml"
    bad.write_text("agent: {learning_rat: 0.1}\n")
    with pytest.raises(ValueError, match="learning_rat"):
        parse_args(["--preset", str(bad)])


def test_yaml_numbers_in_exponent_form_are_floats(tmp_path):
    """PyYAML reads ``1e-6`` as a string (YAML 1.1); presets and bench variants read it as the number it is."""
    import tacbpm_tasks
    from tacbpm.config_io import apply_overrides, load_yaml, parse_yaml, to_yaml

    assert parse_yaml("a: 1e-6\nb: 1.5\nc: 3\nd: '1e-6'\ne: -2E+3\nf: .inf\ng: 1_000") == {
        "a": 1e-6,
        "b": 1.5,
        "c": 3,
        "d": "1e-6",
        "e": -2000.0,
        "f": float("inf"),
        "g": 1000,
    }
    assert parse_yaml("a: -.5\nb: ._\nc: 1.2.3") == {"a": -0.5, "b": "._", "c": "1.2.3"}
    # what a run writes (config.yaml) reads back the same: strings that look like floats are quoted
    data = {"name": "1234e56", "other": "8e12345", "x": 1e-6, "y": "-.5", "z": 3, "w": 2.5}
    assert parse_yaml(to_yaml(data)) == data
    preset = tmp_path / "p.yaml"
    preset.write_text("env:\n  sim: {tolerance: 1e-6, ls_tolerance: 1e-3}\n")
    base = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=2, device="cpu")
    sim = apply_overrides(base, load_yaml(preset)["env"], what=str(preset)).sim
    assert sim.tolerance == 1e-6 and sim.ls_tolerance == 1e-3


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_variant_saved_config_builds_the_runner_config_it_trained_with(variant):
    """config.yaml holds the resolved agent; loaded back (a resume, a reader) it builds the same train dict."""
    import yaml

    from tacbpm.config_io import from_plain, to_plain
    from tacbpm.runners.variants import resolve_agent

    teacher = {
        "obs_groups": {"actor": ["student", "goal", "privileged"]},
        "actor_cfg": {"hidden_dims": [64, 32], "offset_slice": [0, 22]},
        "actor_state_dict": {},
    }
    parsed = AgentCfg(learning_rate=3e-4)
    before = to_plain(parsed)
    resolved = resolve_agent(variant, parsed, teacher)
    assert to_plain(parsed) == before  # the parsed config is not modified
    saved = from_plain(AgentCfg, yaml.safe_load(yaml.safe_dump(to_plain(resolved))), what="config.yaml agent")
    assert saved == resolved
    assert resolve_agent(variant, saved, teacher) == saved  # a resume resolves to the same settings
    assert ppo_train_dict(saved, FAKE_ENV) == ppo_train_dict(resolved, FAKE_ENV)
    expected_obs = ("student", "goal", "privileged") if variant == "pretrained-actor" else ("student", "goal")
    assert resolved.actor_obs == expected_obs
    if variant == "scratch":  # the teachers' action head, without the prior
        assert resolved.actor_class == "target_residual"
    if variant == "scratch-plain":
        assert resolved.actor_class == "mlp"
    if variant == "pretrained-actor":
        assert resolved.actor_class == "target_residual" and resolved.actor_hidden_dims == (64, 32)
        with pytest.raises(ValueError, match="not a PPO policy checkpoint"):
            resolve_agent(variant, parsed, {"kind": "prior"})


def test_a_resume_keeps_the_agent_its_run_saved(tmp_path):
    """A run saved before a variant's defaults changed (scratch on raw targets) resumes with what it saved."""
    import dataclasses

    import torch

    import tacbpm_tasks
    from tacbpm.cli import train as train_cli
    from tacbpm.config_io import dump_yaml

    env = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("block_03",), num_envs=4, device="cpu")
    agent = dataclasses.replace(AgentCfg(), actor_class="mlp", actor_obs=("student", "goal"))
    run = tmp_path / "run"
    run.mkdir()
    dump_yaml(
        run / "config.yaml", {"task": "InHandAnyPose", "variant": "scratch", "seed": 0, "env": env, "agent": agent}
    )
    torch.save({"kind": "ppo"}, run / "model_0.pt")
    args = train_cli.parse_args(["--resume", str(run)])
    assert args.variant == "scratch" and args.agent.actor_class == "mlp"


def test_saved_reward_configs_load_as_weights_or_terms_with_params():
    from tacbpm.config_io import env_cfg_from_dict, parse_yaml, to_plain, to_yaml
    from tacbpm_tasks import RewardTermCfg

    old = {"task": "InHandAnyPose", "reward": {"goal_reached": 50.0, "object_drop": -50.0}}
    assert env_cfg_from_dict(old, what="old run").reward == {"goal_reached": 50.0, "object_drop": -50.0}
    new = {
        "task": "InHandAnyPose",
        "reward": {"goal_reached": 50.0, "object_rot_dist_inv": {"weight": 0.5, "params": {"eps": 0.2}}},
    }
    cfg = env_cfg_from_dict(new, what="new run")
    assert cfg.reward["object_rot_dist_inv"] == RewardTermCfg(weight=0.5, params={"eps": 0.2})
    cfg.validate()
    again = env_cfg_from_dict(parse_yaml(to_yaml(to_plain(cfg))), what="dumped run")  # a dumped run reloads
    assert again.reward == cfg.reward
