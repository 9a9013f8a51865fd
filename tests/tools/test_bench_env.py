"""CPU smoke run of the throughput benchmark (numbers are not asserted: timings are not tests)."""

import json
import subprocess
import sys

import pytest


# 34 s; the GPU smoke runs the tool every lease (its host-syncs stage)
@pytest.mark.slow
def test_bench_env_runs_on_cpu_and_writes_json(tmp_path, repo_root):
    out = tmp_path / "bench.json"
    cmd = [
        sys.executable,
        "tools/bench_env.py",
        "--device",
        "cpu",
        "--worlds",
        "8",
        "--steps",
        "3",
        "--train-iterations",
        "1",
        "--profile",
        "2",
        "--hold",
        "3",
        "--teachers",
        "8",
        "--taxels",
        "--out",
        str(out),
    ]
    run = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    data = json.loads(out.read_text())
    row, taxel_row = data["rows"]
    assert (row["variant"], row["taxels"], taxel_row["variant"], taxel_row["taxels"]) == (
        "base",
        False,
        "base+taxels",
        True,
    )
    assert taxel_row["env_steps_per_s"] > 0 and taxel_row["train_steps_per_s"] is None  # the env only
    # the grids' buffers: raw and reported, 5 pads x 70 taxels x 3 floats per world, and the grid frames
    grids = 2 * 5 * 70 * 12 * 1000 / 2**20
    assert grids < taxel_row["taxel_buffers_mib_per_1k_worlds"] < 1.05 * grids
    for key in (
        "physics_steps_per_s",
        "sim_steps_per_s",
        "env_steps_per_s",
        "train_steps_per_s",
        "batched_single_train_steps_per_s",
        "batched_single_tf32_train_steps_per_s",
        "first_step_s",
        "torch_ops_per_env_step",
    ):
        assert row[key] > 0, key
    # the eight teachers, the eight-sphere scene alone and one PPO over that scene (the ratios' parts)
    for key in ("teachers_train_steps_per_s", "teachers_scene_env_steps_per_s", "teachers_over_single_same_scene"):
        assert row[key] > 0, key
    assert row["train_host_syncs_per_iteration"] is None  # counted on CUDA only
    assert "CPU" in data["device"] and "env/phys" in run.stdout and "batched/env" in run.stdout
    # one world per sphere scale holding its cached grasp for 2 s: all held, nothing overflowed
    assert row["hold_fraction"] == {"sphere_0.3": 1.0, "sphere_0.5": 1.0, "sphere_1.0": 1.0}
    assert row["hold_overflow"] == 0.0
    profile = (tmp_path / "profile_cpu_8.txt").read_text()
    assert "env.step x 2, 8 worlds" in profile and "aten::" in profile
