"""tools/compare_runs.py: two trees of runs are bit-identical, or each difference is named."""

import shutil
import subprocess
import sys

import torch

DATA = "tests/tacbpm/data/checkpoints_f302a6a"


def compare(repo_root, a, b):
    cmd = [sys.executable, str(repo_root / "tools" / "compare_runs.py"), str(a), str(b)]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=repo_root)


def test_a_copy_is_identical_and_one_changed_value_is_named(repo_root, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(repo_root / DATA, other)
    (run,) = (other / "teachers" / "InHandAnyPose").iterdir()  # another stamp: runs match by their log root
    run.rename(run.with_name("2030-01-01_00-00-00_teachers"))
    same = compare(repo_root, repo_root / DATA, other)
    assert same.returncode == 0, same.stdout + same.stderr
    assert "0 differences" in same.stdout
    (run,) = (other / "distill" / "InHandAnyPose").iterdir()
    payload = torch.load(run / "model_0.pt", weights_only=False)
    key = next(iter(payload["student_state_dict"]))
    payload["student_state_dict"][key].view(-1)[0] += 1e-6  # one float's last bits
    torch.save(payload, run / "model_0.pt")
    changed = compare(repo_root, repo_root / DATA, other)
    assert changed.returncode == 1
    assert f"distill/InHandAnyPose/model_0.pt: student_state_dict.{key} differs" in changed.stdout
    assert "1 differences" in changed.stdout
