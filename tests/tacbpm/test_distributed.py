"""Two CPU processes on gloo (torchrun): gradients all-reduced, both ranks end with identical parameters.

Covered: single-policy PPO, the several-teacher mode (one PPO per partition) and distillation.
"""

import re
import subprocess
import sys

import pytest

TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "-m"]


def checksums(run):
    """Parameter checksum per rank printed at the end of a distributed run."""
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    sums = dict(re.findall(r"rank (\d) parameter checksum (\S+)", run.stdout))
    assert set(sums) == {"0", "1"}, run.stdout[-2000:]
    return sums


def test_two_ranks_on_gloo_end_identical(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        "2",
        "-m",
        "tacbpm.cli.train",
        "--object",
        "sphere_0.5",
        "--num-envs",
        "4",
        "--max-iterations",
        "2",
        "--distributed",
        "--device",
        "cpu",
        "--log-root",
        str(tmp_path),
        "--no-progress",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    sums = dict(re.findall(r"rank (\d) parameter checksum (\S+)", run.stdout))
    assert set(sums) == {"0", "1"}, run.stdout[-2000:]
    assert sums["0"] == sums["1"]  # rank-specific seeds: they would differ without broadcast + all-reduce
    (run_dir,) = (tmp_path / "InHandAnyPose").iterdir()  # only rank 0 writes a run folder
    assert (run_dir / "model_1.pt").is_file() and (run_dir / "log.mcap").is_file()


def test_distributed_needs_torchrun(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "tacbpm.cli.train", "--distributed", "--num-envs", "4", "--log-root", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert run.returncode != 0 and "needs torchrun" in run.stderr


@pytest.mark.slow  # 30 s; two PPO ranks ending identical stay in the default suite (test_two_ranks_on_gloo_...)
def test_teachers_and_distillation_on_two_ranks_end_identical(tmp_path):
    common = ["--num-envs", "4", "--max-iterations", "2", "--device", "cpu", "--distributed", "--no-progress"]
    teachers = subprocess.run(
        [*TORCHRUN, "tacbpm.cli.train", "--teachers", "sphere_0.3,sphere_0.5", *common, "--log-root", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    sums = checksums(teachers)
    assert sums["0"] == sums["1"]  # both teachers' actors, summed
    (run_dir,) = (tmp_path / "InHandAnyPose").iterdir()
    assert (run_dir / "teacher_sphere_0.3.pt").is_file() and (run_dir / "teacher_sphere_0.5.pt").is_file()
    distill = subprocess.run(
        [*TORCHRUN, "tacbpm.cli.distill", "--teachers", str(run_dir), *common, "--log-root", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    sums = checksums(distill)
    assert sums["0"] == sums["1"]  # the latent controller (encoder, prior, decoder) after two updates
    bundles = list((tmp_path / "InHandAnyPose").glob("*_distill/prior.pt"))
    assert len(bundles) == 1  # written by rank 0 only
