"""Grasp-to-AnyPose through the CLIs on CPU: teacher -> distillation -> downstream (main, scratch) -> Table V."""

import csv
import subprocess
import sys

import pytest
import torch


def cli(module, *args):
    run = subprocess.run([sys.executable, "-m", f"tacbpm.cli.{module}", *args], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    return run


# ~89 s on 2 cores: the whole arm-hand pipeline (the task's env, rewards and host reads stay in the default suite)
@pytest.mark.slow
def test_grasp_pipeline_trains_distills_finetunes_and_evaluates(tmp_path):
    runs = str(tmp_path / "runs")
    common = ("--num-envs", "8", "--max-iterations", "2", "--no-progress", "--log-root", runs)
    cli("train", "--task", "GraspAnyPose", "--object", "rubber_hammer", *common, "--name", "teacher")
    root = tmp_path / "runs" / "GraspAnyPose"
    (teacher,) = root.glob("*_teacher")
    actor_cfg = torch.load(teacher / "model_1.pt", weights_only=False)["actor_cfg"]
    assert actor_cfg["offset_mask"] == [True] * 22 + [False] * 7  # no previous-target offset on the arm
    cli("distill", "--teachers", str(teacher), *common, "--name", "distill")
    (distill,) = root.glob("*_distill")
    bundle = torch.load(distill / "prior.pt", weights_only=False)
    meta = bundle["meta"]
    assert meta["task"] == "GraspAnyPose" and meta["num_actions"] == 29
    assert meta["obs_dims"]["student"] == 291 and list(meta["teachers"]) == ["rubber_hammer"]
    for variant in ("main", "scratch"):
        prior = ("--prior", str(distill / "prior.pt")) if variant == "main" else ()
        cli(
            "train",
            "--task",
            "GraspAnyPose",
            "--object",
            "small_hammer",
            *prior,
            "--variant",
            variant,
            *common,
            "--name",
            variant,
        )
    (main,) = root.glob("*_main")
    (scratch,) = root.glob("*_scratch")
    out = tmp_path / "results"
    cli(
        "eval",
        "--table",
        "grasp",
        "--runs",
        f"scratch={scratch / 'model_1.pt'},ours={main / 'model_1.pt'}",
        "--objects",
        "small_hammer,staples_marker",
        "--episodes",
        "2",
        "--num-envs",
        "2",
        "--out",
        str(out),
    )
    rows = list(csv.DictReader((out / "grasp.csv").open()))
    assert [r["object"] for r in rows] == ["small_hammer", "staples_marker"]
    for r in rows:
        for m in ("scratch", "ours"):
            assert 0.0 <= float(r[f"{m}_success"]) <= 1.0
            assert 0.0 <= float(r[f"{m}_pos_err_cm"]) <= 20.0 and 0.0 <= float(r[f"{m}_rot_err_deg"]) <= 20.0
    assert "Pos. err. [cm]" in (out / "grasp.md").read_text()
    refused = subprocess.run(
        [sys.executable, "-m", "tacbpm.cli.export", "--checkpoint", str(main / "model_1.pt"), "--out", "x.onnx"],
        capture_output=True,
        text=True,
    )
    assert refused.returncode == 2 and "GraspAnyPose policy" in refused.stderr
