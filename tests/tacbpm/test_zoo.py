"""The committed zoo: every entry loads like a checkpoint, and a policy still scores what its manifest says."""

from pathlib import Path

import pytest
import torch
import yaml
from scipy.stats import binomtest

import tacbpm_tasks
from tacbpm.eval.policy import load_policy
from tacbpm.eval.protocol import evaluate
from tacbpm.runners.checkpoint import env_signature

ZOO = Path(__file__).resolve().parents[2] / "zoo"
MANIFEST = yaml.safe_load((ZOO / "manifest.yaml").read_text())


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_zoo_entry_is_small_complete_and_loads(name):
    entry = MANIFEST[name]
    path = ZOO / entry["file"]
    assert path.stat().st_size < 3e6
    for key in ("task", "object", "commit", "card", "env_steps", "train_command", "eval"):
        assert entry.get(key) is not None, f"{name}: manifest lacks {key}"
    payload = torch.load(path, map_location="cpu", weights_only=False)
    assert "critic_state_dict" not in payload and "optimizer_state_dict" not in payload
    env = tacbpm_tasks.make(entry["task"], object=entry["object"], num_envs=2)
    policy, _ = load_policy(path, env.get_observations(), env_signature(env), "cpu")
    assert policy(env.get_observations()).shape == (2, env.num_actions)


TEACHERS = sorted(n for n, e in MANIFEST.items() if e.get("kind") == "teacher")


@pytest.mark.parametrize("name", TEACHERS)
def test_zoo_teacher_scores_what_its_manifest_says(name):
    """16 attempts of the protocol on CPU: a policy that lost its skill (or a loader that broke it) fails here."""
    entry = MANIFEST[name]
    cfg = tacbpm_tasks.evaluation_setting(
        tacbpm_tasks.load_env_cfg(entry["task"], objects=(entry["object"],), num_envs=16, device="cpu")
    )
    env = tacbpm_tasks.make_from_cfg(cfg)
    policy, _ = load_policy(ZOO / entry["file"], env.get_observations(), env_signature(env), "cpu")
    result = evaluate(env, policy, 16).summary()
    wins = round(result["success"] * result["attempts"])
    # two-sided binomial test of the 16 attempts against the recorded 1000-attempt rate
    p = binomtest(wins, result["attempts"], entry["eval"]["success"]).pvalue
    assert p > 1e-3, f"{wins}/16 successes against the manifest's {entry['eval']['success']:.3f} (p = {p:.2g})"
    if entry["eval"]["success"] >= 0.6:  # and far above chance (a random policy: ~0 % within 0.2 rad)
        above = binomtest(wins, result["attempts"], 0.05, alternative="greater").pvalue
        assert above < 1e-3, f"{wins}/16 successes is not clearly above a 5 % chance rate (p = {above:.2g})"
