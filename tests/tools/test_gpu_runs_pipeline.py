"""``tools/gpu_runs.sh pipeline`` on CPU (slow, ~7 min): a slice, its state packed, restored on a "fresh machine"
(the run folders deleted), and the next call finds every stage done without training or evaluating again."""

import os
import shutil
import subprocess
import sys

import pytest


def stage(repo_root, tmp_path, out, env_extra=None):
    env = dict(os.environ, OUT=str(out), RUNS=str(tmp_path / "runs"), PIPELINE_PRESET="tiny", DEVICE="cpu")
    env["RESUME"] = str(tmp_path / "resume")  # not the checkout's .resume/
    env.update(env_extra or {})
    done = subprocess.run(
        ["bash", "tools/gpu_runs.sh", "pipeline", "900"], cwd=repo_root, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done.stdout


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_pipeline_slices_survive_a_fresh_machine(repo_root, tmp_path):
    teachers = tmp_path / "teachers_run"
    cmd = [sys.executable, "-m", "tacbpm.cli.train", "--teachers", "spheres", "--num-envs", "16"]
    cmd += ["--max-iterations", "1", "--device", "cpu", "--no-progress", "--log-root", str(teachers)]
    subprocess.run(cmd, check=True, capture_output=True)
    (run,) = (teachers / "InHandAnyPose").iterdir()
    first = stage(repo_root, tmp_path, tmp_path / "out1", {"TEACHERS_DIR": str(run)})
    assert "pipeline complete" in first
    resume = tmp_path / "resume" / "pipeline"
    resume.mkdir(parents=True)
    for piece in (tmp_path / "out1").glob("pipeline_state.tar.part-*"):
        shutil.copy(piece, resume)
    shutil.rmtree(tmp_path / "runs")  # a fresh machine: nothing of the first call's runs is left
    second = stage(repo_root, tmp_path, tmp_path / "out2")  # the teachers come with the state
    assert "unpacked" in second and "[eval] done" in second and "$ tacbpm-" not in second
    assert second.count("] done:") == 9  # two priors, six downstream runs, the evaluation
