"""The teacher A/B harness on CPU: rows per variant, resumable calls, overrides that reach the run."""

import json
import subprocess
import sys
import tarfile

import pytest
import torch
import yaml


def run_ab(repo_root, variants, root, out, *extra):
    cmd = [sys.executable, "-m", "tools.ab_teacher", "--variants", str(variants), "--device", "cpu"]
    cmd += ["--root", str(root), "--out", str(out), "--commit", "test", *extra]
    done = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-2000:]
    return done.stdout


@pytest.mark.slow  # ~62 s on 2 cores: two tiny teacher runs and their resume
def test_ab_rows_are_resumable_and_carry_their_overrides(repo_root, tmp_path):
    small = {"scene": {"num_envs": 8}}
    spec = {
        "preset": "teacher_sphere",
        "object": "sphere_0.5",
        "env_steps": 8 * 16 * 2,  # two iterations
        "eval_episodes": 8,
        "eval_envs": 8,
        "variants": {
            "a": {"env": small},
            "b": {"env": {**small, "reward": {"object_rot_dist_inv": 0.0}}, "agent": {"reward_scale": 1.0}},
        },
    }
    variants = tmp_path / "ab.yaml"
    variants.write_text(yaml.safe_dump(spec))
    root, out = tmp_path / "root", tmp_path / "out"
    run_ab(repo_root, variants, root, out, "--only", "a")
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert [r["variant"] for r in rows] == ["a"] and rows[0]["env_steps"] == 256
    assert rows[0]["summary"]["attempts"] == 8 and rows[0]["card"] == "CPU"
    with tarfile.open(out / "ab_state.tar") as tar:
        names = tar.getnames()
    assert "rows.jsonl" in names and "a/preset.yaml" in names
    assert not any(n.endswith(".pt") for n in names)  # a finished variant travels as its row
    # a fresh machine: nothing under the new root but what the state tar brings; a is done, only b trains
    root = tmp_path / "root2"
    log = run_ab(repo_root, variants, root, out, "--state", str(out / "ab_state.tar"))
    assert "files restored" in log
    assert "tacbpm.cli.train" in log and log.count("--name") == 1
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert [r["variant"] for r in rows] == ["a", "b"]
    table = (out / "teachers.md").read_text()
    assert "| a | test | CPU | CPU |" in table and '"object_rot_dist_inv": 0.0' in table
    config = yaml.safe_load((root / "b" / "run" / "config.yaml").read_text())  # the folder it named (--run-dir)
    assert config["env"]["reward"]["object_rot_dist_inv"] == 0.0 and config["agent"]["reward_scale"] == 1.0
    with tarfile.open(out / "b.tar") as tar:
        (ckpt,) = [m for m in tar.getmembers() if m.name.endswith(".pt")]
        payload = torch.load(tar.extractfile(ckpt), map_location="cpu", weights_only=False)
    assert "optimizer_state_dict" not in payload and "actor_state_dict" in payload


def test_state_tar_carries_each_unfinished_variant_newest_checkpoint(repo_root, tmp_path):
    from tools import ab_teacher

    root = tmp_path / "root"
    (root / "rows.jsonl").parent.mkdir(parents=True)
    (root / "rows.jsonl").write_text(json.dumps({"variant": "done"}) + "\n")
    for variant, iterations in (("done", (9,)), ("going", (4, 12))):
        run = root / variant / "run"
        run.mkdir(parents=True)
        (root / variant / "preset.yaml").write_text("task: InHandAnyPose\n")
        (run / "config.yaml").write_text("task: InHandAnyPose\n")
        (run / "log.mcap").write_bytes(b"x")
        for it in iterations:
            torch.save({"iter": it}, run / f"model_{it}.pt")
    ab_teacher.save_state(root, tmp_path / "state.tar")
    with tarfile.open(tmp_path / "state.tar") as tar:
        names = set(tar.getnames())
    going = "going/run/"
    assert {f"{going}model_12.pt", f"{going}config.yaml", f"{going}log.mcap", "going/preset.yaml"} <= names
    assert f"{going}model_4.pt" not in names and not any(n.startswith("done/run") for n in names)
    fresh = tmp_path / "fresh"
    assert ab_teacher.restore_state(tmp_path / "state.tar", fresh) == len(names)
    assert torch.load(fresh / going / "model_12.pt")["iter"] == 12
    assert ab_teacher.restore_state(tmp_path / "state.tar", fresh) == 0  # what is there stays
