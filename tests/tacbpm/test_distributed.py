"""Two CPU processes on gloo (torchrun): gradients all-reduced, both ranks end with identical parameters."""

import re
import subprocess
import sys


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
