"""The GPU smoke run's stage runner on CPU: time-outs, skipped dependants, checks, the memory stage alone.

The stages here are small Python commands, so the runner's rules are checked in seconds; the real stages run on a
GPU in the campaign's ``gpu-smoke`` unit (and on CPU, slowly, in the slow test at the end).
"""

import json
import sys
import time
from pathlib import Path

import pytest

from tools import gpu_smoke as g


def py(code):
    return lambda ctx: [sys.executable, "-c", code]


def stamp(name):
    """A command that writes when it started and ended beside the logs (to see which stages overlapped)."""
    code = (
        "import json, sys, time; t0 = time.time(); time.sleep(0.6); "
        f"open({name!r} + '.t', 'w').write(json.dumps([t0, time.time()])); print('done')"
    )
    return lambda ctx: [sys.executable, "-c", code.replace(f"open({name!r}", f"open({str(ctx.path(name))!r}")]


def test_a_failed_or_timed_out_stage_hides_nothing_but_its_dependants(tmp_path):
    stages = [
        g.Stage(name="slow", what="sleeps past its time-out", timeout=1.0, command=py("import time; time.sleep(30)")),
        g.Stage(name="crash", what="exits 3", timeout=20, command=py("print('boom'); raise SystemExit(3)")),
        g.Stage(name="after-crash", what="needs crash", timeout=20, command=py("print('x')"), needs=("crash",)),
        g.Stage(name="fine", what="prints", timeout=20, command=py("print('all good')")),
        g.Stage(name="after-fine", what="needs fine", timeout=20, command=py("print('next')"), needs=("fine",)),
    ]
    ctx = g.Ctx(device="cpu", work=tmp_path, timeout_scale=1)
    t0 = time.time()
    rows = {r["stage"]: r for r in g.run_stages(ctx, stages, jobs=4)}
    assert time.time() - t0 < 15  # the sleeper was killed at its time-out, not waited for
    assert rows["slow"]["exit"] == 124 and "ran past its 1 s" in rows["slow"]["problem"]
    assert rows["crash"]["exit"] == 3 and rows["crash"]["last_line"] == "boom" and not rows["crash"]["ok"]
    assert rows["after-crash"]["exit"] is None and rows["after-crash"]["problem"] == "skipped: crash failed"
    assert rows["fine"]["ok"] and rows["fine"]["last_line"] == "all good" and rows["after-fine"]["ok"]
    md = g.table(list(rows.values()), "cpu", "CPU")
    assert "| crash | exits 3 | 3 |" in md and "**skipped: crash failed**" in md and "2 of 5 stages passed" in md


def test_a_check_that_fails_or_cannot_read_the_output_fails_its_stage(tmp_path):
    stages = [
        g.Stage(name="checked", what="a figure", timeout=20, command=py("print('value 7')"),
                check=lambda ctx, log: (None if "value 7" in log else "no value", {"value": 7})),
        g.Stage(name="wrong", what="a figure", timeout=20, command=py("print('value 8')"),
                check=lambda ctx, log: (None if "value 7" in log else "no value 7", {})),
        g.Stage(name="unreadable", what="a file", timeout=20, command=py("pass"),
                check=lambda ctx, log: (None, json.loads(ctx.path("missing.json").read_text()))),
    ]  # fmt: skip
    rows = {r["stage"]: r for r in g.run_stages(g.Ctx(device="cpu", work=tmp_path, timeout_scale=1), stages, jobs=2)}
    assert rows["checked"]["ok"] and rows["checked"]["figures"] == {"value": 7}
    assert rows["wrong"]["exit"] == 0 and rows["wrong"]["problem"] == "no value 7"
    assert rows["unreadable"]["problem"].startswith("its output does not read: FileNotFoundError")


def test_stages_overlap_up_to_jobs_but_the_memory_stage_runs_alone(tmp_path):
    stages = [
        g.Stage(name="alone", what="measures the device", timeout=20, command=stamp("alone"), alone=True),
        g.Stage(name="a", what="", timeout=20, command=stamp("a")),
        g.Stage(name="b", what="", timeout=20, command=stamp("b")),
        g.Stage(name="c", what="", timeout=20, command=stamp("c")),
    ]
    ctx = g.Ctx(device="cpu", work=tmp_path, timeout_scale=1)
    assert all(r["ok"] for r in g.run_stages(ctx, stages, jobs=2))
    t = {s.name: json.loads(ctx.path(s.name + ".t").read_text()) for s in stages}
    assert all(t["alone"][1] <= t[n][0] for n in "abc")  # nothing started before the memory stage ended
    assert t["a"][0] < t["b"][1] and t["b"][0] < t["a"][1]  # two at once
    assert t["c"][0] >= min(t["a"][1], t["b"][1])  # the third waited for a free slot


def test_the_call_deadline_cuts_a_stage_and_one_with_no_time_left_is_not_started(tmp_path, monkeypatch):
    monkeypatch.setattr(g, "GRACE_SECONDS", 0.5)
    monkeypatch.setattr(g, "MIN_STAGE_SECONDS", 1.0)
    ctx = g.Ctx(device="cpu", work=tmp_path, timeout_scale=1)
    stages = [g.Stage(name="long", what="", timeout=600, command=py("import time; time.sleep(60)")),
              g.Stage(name="later", what="", timeout=600, command=py("print(1)"))]  # fmt: skip
    t0 = time.time()
    rows = {r["stage"]: r for r in g.run_stages(ctx, stages, jobs=1, deadline=time.time() + 3.5)}
    assert time.time() - t0 < 10  # cut at the deadline (less the grace), not after its 600 s
    assert rows["long"]["exit"] == 124 and rows["long"]["problem"].startswith("stopped at the call's deadline")
    assert rows["later"]["exit"] is None and rows["later"]["problem"] == "skipped: no time left"


def test_parity_is_judged_against_the_cpu_reference_interval(tmp_path, monkeypatch):
    ctx = g.Ctx(device="cuda:0", work=tmp_path)
    (tmp_path / "parity").mkdir()
    header = "object,attempts,success,success_ci,success_wilson_low,success_wilson_high,steps,steps_ci,drop\n"
    ref = tmp_path / "ref.json"
    ref.write_text(json.dumps({"success": 0.943, "attempts": 1024, "commit": "abc1234"}))
    monkeypatch.setattr(g, "REFERENCE", ref)
    # two independent samples of 1024: they may lie 1.96 * sqrt(2 * 0.943 * 0.057 / 1024) ~ 2.0 points apart
    for success, ok in ((0.943, True), (0.96, True), (0.925, True), (0.92, False), (0.97, False)):
        (tmp_path / "parity" / "parity.csv").write_text(header + f"sphere_0.5,1024,{success},0.01,0,1,20,1,0.04\n")
        problem, figures = g.check_parity(ctx, "")
        assert (problem is None) == ok, (success, problem)
        assert (
            figures["cpu_success"] == 0.943 and figures["attempts"] == 1024 and 0.015 < figures["allowed_gap"] < 0.025
        )
    monkeypatch.setattr(g, "REFERENCE", tmp_path / "none.json")
    problem, _ = g.check_parity(ctx, "")
    assert "no CPU reference" in problem


def test_the_auto_stage_reads_the_count_and_sets_the_measured_memory_beside_the_estimate(tmp_path):
    ctx = g.Ctx(device="cuda:0", work=tmp_path)
    ctx.results["auto-envs"] = {"device_peak_mib": 30000}
    log = ("# stage auto-envs\n--num-envs auto: 32768 worlds (70.1 of 79.2 GiB free on cuda:0; about 645 MiB per 1k "
           "worlds, 15 % kept back; the config asks for 32768)\n")  # fmt: skip
    problem, figures = g.check_auto_envs(ctx, log)
    assert problem is None
    assert figures == {"worlds": 32768, "estimate_mib": 21135, "measured_mib": 30000, "measured_over_estimate": 1.419}
    assert g.check_auto_envs(ctx, "# stage auto-envs\n")[0] == "no '--num-envs auto' line"
    cpu = "--num-envs auto: 8192 worlds (the config's; on cpu no device memory to plan)\n"
    assert g.check_auto_envs(ctx, cpu) == (None, {"worlds": 8192})


def test_every_stage_the_issue_names_is_there_and_depends_only_on_earlier_ones():
    names = [s.name for s in g.STAGES]
    assert {"pipeline", "parity", "axis-teacher", "grasp-teacher", "taxel-teacher", "export", "play-record",
            "dry-run", "auto-envs", "host-syncs", "taxel-prior", "robustness"} == set(names)  # fmt: skip
    for k, stage in enumerate(g.STAGES):
        assert set(stage.needs) <= set(names[:k]), stage.name
    with pytest.raises(ValueError, match="unknown stages"):
        g.smoke("cpu", Path("/nonexistent"), only=["pipline"])


@pytest.mark.slow  # ~6 min on 2 cores: the real stages that need no pipeline, on CPU at the stages' sizes
def test_the_real_teacher_stages_pass_on_cpu(tmp_path):
    data = g.smoke("cpu", tmp_path, only=["axis-teacher", "grasp-teacher", "taxel-teacher"], jobs=2)
    assert data["passed"], (tmp_path / "smoke.md").read_text()


def test_the_robustness_stage_wants_every_cell_and_the_plot(tmp_path):
    ctx = g.Ctx(device="cpu", work=tmp_path)
    assert g.check_robustness(ctx, "")[0] == "no robustness table and plot"
    folder = tmp_path / "robustness"
    folder.mkdir(parents=True)
    header = "perturbation,level,unit,attempts,success,success_ci,success_wilson_low,success_wilson_high,steps,drop\n"
    cell = "push,{},m/s,256,0.9,0.03,0.86,0.93,22,0.1"
    rows = ["nominal,0,,256,0.95,0.02,0.92,0.97,20,0.05"] + [cell.format(v) for v in range(9)]
    (folder / "robustness.csv").write_text(header + "\n".join(rows) + "\n")
    (folder / "robustness.png").write_bytes(b"\x89PNG")
    problem, figures = g.check_robustness(ctx, "")
    assert problem is None and figures == {"cells": 10, "nominal": 0.95, "worst": "push 0: 0.900"}
    (folder / "robustness.csv").write_text(header + "\n".join(rows[:3]) + "\n")
    assert g.check_robustness(ctx, "")[0] == "3 cells, 10 expected"
