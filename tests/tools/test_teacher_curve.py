"""tools/teacher_curve.py on CPU: checkpoints of one run evaluated, placed at their training minutes, cached."""

import csv
import subprocess
import sys

import pytest


def curve(repo_root, *args):
    done = subprocess.run(
        [sys.executable, "tools/teacher_curve.py", *args], cwd=repo_root, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


# 28 s (evaluates each saved iteration of a run)
@pytest.mark.slow
def test_curve_rows_follow_the_run_and_are_cached(repo_root, tmp_path, tiny_run):
    run = tiny_run  # read only: the curve and its cache go to tmp_path
    ckpts = sorted(run.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    assert len(ckpts) >= 2
    out = tmp_path / "curve"
    args = ["--log", str(run), "--label", "tiny", "--episodes", "4", "--num-envs", "4", "--out", str(out)]
    args += ["--checkpoints", f"{ckpts[0]},{ckpts[-1]}", "--point", "ref=0.01:0.5:0.1"]
    log = curve(repo_root, *args)
    assert log.count("% at") == 2 and (out.with_suffix(".png")).stat().st_size > 0
    with open(out.with_suffix(".csv")) as f:
        rows = list(csv.DictReader(f))
    assert [r["checkpoint"] for r in rows] == [ckpts[0].name, ckpts[-1].name]
    assert 0 < float(rows[0]["train_min"]) < float(rows[1]["train_min"])
    assert int(rows[1]["env_steps"]) > int(rows[0]["env_steps"]) and rows[0]["attempts"] == "4"
    assert "% at" not in curve(repo_root, *args)  # both cached: nothing evaluated again
