"""Evaluation protocol, confidence intervals and table layouts."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tacbpm.eval.protocol import evaluate, grasp_summary
from tacbpm.eval.stats import mean_ci, rate_ci, wilson_interval
from tacbpm.eval.tables import generalist_table, grasp_table, object_table, transfer_table

PAPER_SEEN_SCRATCH = [24.50, 25.20, 99.80, 20.40, 14.60, 10.20, 8.40, 5.10]
PAPER_UNSEEN_SCRATCH = [4.90, 3.30, 18.30, 11.70, 13.80, 13.50, 11.80, 14.50]


def test_intervals_reproduce_the_papers_printed_values():
    assert round(100 * rate_ci(245, 1000), 2) == 2.67  # sphere (0.3), from scratch: 24.50 ± 2.67 %
    assert round(100 * rate_ci(998, 1000), 2) == 0.28  # sphere (0.5): 99.80 ± 0.28 %
    mean, ci = mean_ci(PAPER_SEEN_SCRATCH)
    assert mean == pytest.approx(26.03, abs=0.0051) and round(ci, 2) == 21.29  # Seen Avg. (26.025 printed half-up)
    mean, ci = mean_ci(PAPER_UNSEEN_SCRATCH)
    assert mean == pytest.approx(11.47, abs=0.0051) and round(ci, 2) == 3.47  # Unseen Avg. (11.475)


def test_wilson_column_equals_the_libraries():
    from scipy.stats import binomtest

    for k, n in ((245, 1000), (0, 50), (50, 50), (7, 16)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


class FakeEnv:
    """Episodes end by success after 3 steps when the action is positive, else time out at 100."""

    def __init__(self, n=4, cap=100):
        self.num_envs, self.num_actions, self.max_episode_length, self.device = n, 2, cap, "cpu"
        self.t = torch.zeros(n, dtype=torch.long)
        self.rot_err = torch.full((n,), 1.0)

    def get_observations(self):
        return TensorDict({"x": torch.zeros(self.num_envs, 1)}, batch_size=[self.num_envs])

    def step(self, actions):
        self.t += 1
        succeed = (actions[:, 0] > 0) & (self.t >= 3)
        timeout = self.t >= self.max_episode_length
        done = succeed | timeout
        extras = {
            "success": succeed,
            "drop": torch.zeros_like(done),
            "nonfinite": torch.zeros_like(done),
            "episode_length": self.t.clone(),
            "rot_err": torch.where(succeed, 0.1, 1.0),
            "time_outs": timeout,
        }
        self.t[done] = 0
        return self.get_observations(), torch.zeros(self.num_envs), done.long(), extras


@pytest.mark.parametrize(("sign", "rate", "steps"), [(1.0, 1.0, 3.0), (-1.0, 0.0, 100.0)])
def test_always_and_never_succeeding_policies(sign, rate, steps):
    env = FakeEnv(n=4)
    attempts = evaluate(env, lambda obs: torch.full((4, 2), sign), attempts=10)
    assert len(attempts.success) == 10  # ceil(10 / 4) = 3 episodes per world, 10 counted
    s = attempts.summary()
    assert s["success"] == rate and s["steps"] == steps and s["success_ci"] == 0.0
    assert s["rotation_progress"] == pytest.approx(0.9 if rate else 0.0)


def test_object_table_markdown_fixture():
    s = {
        "attempts": 1000,
        "success": 0.245,
        "success_ci": rate_ci(245, 1000),
        "success_wilson_low": 0.2192,
        "success_wilson_high": 0.2727,
        "steps": 79.4,
        "steps_ci": 2.27,
        "drop": 0.1,
        "drop_ci": 0.0186,
        "rotation_progress": 0.4,
        "rotation_progress_ci": 0.02,
    }
    md, csv_text = object_table({"sphere_0.3": s})
    assert md.splitlines()[2] == (
        "| sphere_0.3 | 1000 | 24.50±2.67% | [21.92, 27.27]% | 79.40±2.27 | 10.00±1.86% | 0.40±0.02 |"
    )
    assert csv_text.splitlines()[1].startswith("sphere_0.3,1000,0.245,")


def test_generalist_table_layout_and_best_marks():
    def row(p, steps):
        return {"success": p, "success_ci": rate_ci(round(1000 * p), 1000), "steps": steps, "steps_ci": 1.0}

    results = {
        "From scratch": {
            "sphere_0.3": row(0.245, 79.4),
            "sphere_0.4": row(0.252, 79.81),
            "block_01": row(0.183, 85.26),
        },
        "Ours": {"sphere_0.3": row(0.973, 31.07), "sphere_0.4": row(0.984, 27.58), "block_01": row(0.795, 61.1)},
    }
    md, _ = generalist_table(results, ["sphere_0.3", "sphere_0.4"], ["block_01"])
    lines = md.splitlines()
    assert lines[0] == "| Case | From scratch Succ. ↑ | From scratch Steps† ↓ | Ours Succ. ↑ | Ours Steps† ↓ |"
    assert lines[2] == "| sphere_0.3 | 24.50±2.67% | 79.40±1.00 | **97.30±1.00%** | **31.07±1.00** |"
    assert lines[4].startswith("| **Seen Avg.** | 24.85±0.69% |")
    assert lines[5].startswith("| block_01 |") and lines[6].startswith("| **Unseen Avg.** |")
    md3, _ = transfer_table(results, ["sphere_0.3", "block_01"])
    assert md3.splitlines()[3].startswith("| Ours | **97.30±1.00%** | **31.07±1.00** |")


def test_grasp_summary_counts_failures_at_the_caps_and_caps_every_error():
    success = np.array([True, False, False, True])
    pos = np.array([3.0, 50.0, 5.0, 25.0])  # a failure's own error never counts; 25 cm is capped
    rot = np.array([2.0, 1.0, 100.0, 30.0])
    s = grasp_summary(success, pos, rot, cap_cm=20.0, cap_deg=20.0)
    assert s["attempts"] == 4 and s["success"] == 0.5
    assert s["success_ci"] == pytest.approx(1.96 * np.sqrt(0.25 / 4))
    assert s["pos_err_cm"] == pytest.approx((3 + 20 + 20 + 20) / 4)
    assert s["rot_err_deg"] == pytest.approx((2 + 20 + 20 + 20) / 4)
    assert s["pos_err_cm_ci"] == pytest.approx(mean_ci([3, 20, 20, 20])[1])
    never = grasp_summary(np.zeros(8, bool), np.zeros(8), np.zeros(8), cap_cm=20.0, cap_deg=20.0)
    assert never["pos_err_cm"] == 20.0 and never["rot_err_deg"] == 20.0 and never["success"] == 0.0


def test_grasp_table_layout_and_best_marks():
    def row(p, pos, rot):
        return {
            "success": p,
            "success_ci": 0.01,
            "pos_err_cm": pos,
            "pos_err_cm_ci": 0.1,
            "rot_err_deg": rot,
            "rot_err_deg_ci": 0.2,
        }

    results = {
        "RL from scratch": {"small_hammer": row(0.7773, 8.73, 11.09)},
        "TacBPM": {"small_hammer": row(0.9756, 5.46, 8.48)},
    }
    md, csv_text = grasp_table(results, ["small_hammer"])
    lines = md.splitlines()
    assert lines[0].startswith("| Object | RL from scratch Succ. ↑ | RL from scratch Pos. err. [cm] ↓ |")
    assert lines[2] == (
        "| small_hammer | 77.73±1.00% | 8.73±0.10 | 11.09±0.20 | **97.56±1.00%** | **5.46±0.10** | **8.48±0.20** |"
    )
    assert csv_text.splitlines()[1].startswith("small_hammer,0.7773,0.01,8.73,0.1,11.09,0.2,0.9756")


def test_eval_cli_on_the_zoo_teacher_writes_both_files(tmp_path):
    ckpt = "zoo:teacher_sphere_0.5"  # a real policy without training one first (the zoo ships it)
    cmd = [
        sys.executable,
        "-m",
        "tacbpm.cli.eval",
        "--checkpoint",
        str(ckpt),
        "--objects",
        "sphere_0.5,sphere_0.7",
        "--episodes",
        "6",
        "--num-envs",
        "4",
        "--out",
        str(tmp_path / "results"),
        "--name",
        "tiny",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    md = (tmp_path / "results" / "tiny.md").read_text()
    assert "| sphere_0.5 | 6 |" in md and "| sphere_0.7 | 6 |" in md and "Command: `tacbpm-eval" in md
    rows = (tmp_path / "results" / "tiny.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("object,attempts,success")
    assert np.isfinite(float(rows[1].split(",")[2]))


def test_each_layout_reads_back_into_the_results_it_was_made_from():
    """tools/campaign merges the tables of separate units: each layout's CSV must give its results back."""
    from tacbpm.eval.tables import axis_table, generalist_table, grasp_table, read_results, transfer_table

    def s(x):
        return {"success": x, "success_ci": 0.01, "steps": 20 + x, "steps_ci": 1.0}

    r = {"ours": {"sphere_0.3": s(0.9), "sphere_1.1": s(0.5)}, "no-tactile": {"sphere_0.3": s(0.8)}}
    assert read_results("sphere-generalist", generalist_table(r, ["sphere_0.3"], ["sphere_1.1"])[1]) == r
    assert read_results("transfer", transfer_table(r, ["sphere_0.3", "sphere_1.1"])[1]) == r
    g = {"main": {"small_hammer": {"success": 0.5, "success_ci": 0.1, "pos_err_cm": 2.0, "pos_err_cm_ci": 0.1,
                                   "rot_err_deg": 9.0, "rot_err_deg_ci": 1.0}}}  # fmt: skip
    assert read_results("grasp", grasp_table(g, ["small_hammer"])[1]) == g
    f = {"attempts": 10.0, "signed_angle": 100.0, "signed_angle_ci": 5.0, "total_angle": 120.0, "perp_angle": 3.0,
         "drop": 0.1, "success": 0.5, "success_ci": 0.1}  # fmt: skip
    a = {"main": {"block_03": {"+x": f, "-x": {**f, "signed_angle": 80.0}}}}
    assert read_results("axis", axis_table(a, ["+x", "-x"])[1]) == a
    with pytest.raises(ValueError, match="not a transfer table"):
        read_results("transfer", generalist_table(r, ["sphere_0.3"], ["sphere_1.1"])[1])
