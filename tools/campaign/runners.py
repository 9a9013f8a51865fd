"""What each kind of unit runs on the GPU machine: ``run_<kind>(unit, out, ctx)`` and the headline it reports."""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path
from statistics import fmean

from tools import gpu_smoke, teacher_curve
from tools.campaign.paths import AB_ROWS, RECORDS, REPO, ROOT, STATE, CampaignError
from tools.campaign.queue import get_unit, zoo_file
from tools.campaign.records import read_jsonl
from tools.campaign.running import (
    curve_point,
    eval_protocol,
    eval_table,
    eval_worlds,
    new_run,
    pack_run,
    pack_state,
    sh,
    unpack_state,
    write_curve,
)


def run_ab(unit: dict, out: Path, ctx: dict) -> dict:
    from tacbpm.checkpoints import read_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars
    from tools import ab_teacher

    work = ctx["work"] / "ab"
    variants = str(REPO / unit.get("variants_file", "cfg/ab/teachers.yaml"))
    obj, attempts = ab_spec(variants)
    reserve = 45.0 * (1 + len(unit.get("curve", [])))  # evaluation time kept out of the training
    sh(
        [sys.executable, "-m", "tools.ab_teacher", "--variants", variants, "--only", unit["variant"],
         "--device", ctx["device"], "--root", str(work), "--out", str(work / "out"), "--commit", ctx["commit"],
         "--max-seconds", str(int(ctx["deadline"].left() - reserve + 90)), "--eval-reserve", "90"],
        ctx["log"], timeout=ctx["deadline"].left(),
    )  # fmt: skip
    rows = read_jsonl(work / "rows.jsonl")
    row = next((r for r in rows if r["variant"] == unit["variant"]), None)
    if row is None:
        raise CampaignError(f"{unit['variant']} did not reach its env-step budget in this call")
    (out / "row.json").write_text(json.dumps(row, indent=1))
    run = ab_teacher.variant_run(work / unit["variant"])  # the folder ab_teacher named
    scalars = read_run_scalars(run)
    points = []
    for it in unit.get("curve", []):
        ckpt = run / f"model_{it}.pt"
        if not ckpt.is_file() or ctx["deadline"].left() < 40:
            print(f"curve point {it}: {'no checkpoint' if not ckpt.is_file() else 'no time left'}")
            continue
        s = eval_protocol(ckpt, obj, ctx["device"], attempts)
        steps = int(read_checkpoint(ckpt).get("env_steps", 0))
        points.append(curve_point(unit["name"], obj, it, steps, scalars, s))
    write_curve(out / "curve.csv", points)
    pack_run(run, out / "run.tar", logs=True)
    s = row["summary"]
    return {
        "headline": f"{100 * s['success']:.1f} % ({s['attempts']} attempts) after {row['env_steps'] / 1e6:.1f} M "
        f"env steps, {row['train_seconds'] / 60:.1f} train min",
        "result": {"success": s["success"], "env_steps": row["env_steps"]},
    }


def ab_spec(variants: str) -> tuple[str, int]:
    """The A/B file's object and evaluation attempts."""
    from tacbpm.config_io import load_yaml

    spec = load_yaml(variants)
    return spec["object"], int(spec["eval_episodes"])


def run_bench(unit: dict, out: Path, ctx: dict) -> dict:
    worlds = ",".join(str(w) for w in unit["worlds"])
    sh(
        [sys.executable, "tools/bench_env.py", "--device", ctx["device"], "--worlds", worlds,
         "--steps", str(unit.get("steps", 30)), "--profile", "0", "--teachers", "",
         "--train-iterations", str(unit.get("train_iterations", 3)), *(["--taxels"] if unit.get("taxels") else []),
         "--out", str(out / "bench.json")],
        ctx["log"], timeout=ctx["deadline"].left(),
    )  # fmt: skip
    rows = json.loads((out / "bench.json").read_text())
    return {"headline": bench_headline(rows), "result": {}}


def bench_headline(rows: dict | list) -> str:
    rows = rows.get("rows", rows) if isinstance(rows, dict) else rows
    parts = []
    for r in rows:
        ratios = [f"{k} {r[k]:.2f}" for k in ("env_over_physics", "train_over_env") if isinstance(r.get(k), float)]
        label = f"{r.get('worlds')} worlds" + (f" {r['variant']}" if r.get("variant", "base") != "base" else "")
        if r.get("taxels") is not None:  # the taxel rows: the rate itself is the point
            ratios.insert(0, f"{r['env_steps_per_s']:.0f} env-steps/s")
        parts.append(f"{label}: " + ", ".join(ratios))
    return "; ".join(parts)


def teacher_substeps(unit: dict, ctx: dict) -> int:
    """The substeps the unit's rule picks: from the A/B rows landed in the repo or made on this machine."""
    rule = unit.get("substeps")
    if not isinstance(rule, dict):
        return int(rule or 10)
    rows = {}
    for path in (AB_ROWS, ctx["root"] / rule["from"] / "ab" / "rows.jsonl"):
        rows |= {r["variant"]: r for r in read_jsonl(path)}
    if rule["from"] not in rows or rule["base"] not in rows:
        print(f"substeps: no {rule['from']} row yet, so {rule['otherwise']}")
        return int(rule["otherwise"])
    gap = 100 * (rows[rule["base"]]["summary"]["success"] - rows[rule["from"]]["summary"]["success"])
    pick = rule["then"] if gap <= rule["within_points"] else rule["otherwise"]
    print(f"substeps: {rule['from']} is {gap:+.1f} points below {rule['base']}, so {pick}")
    return int(pick)


def run_teachers(unit: dict, out: Path, ctx: dict) -> dict:
    from tacbpm.checkpoints import latest_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars

    objects, attempts = unit["objects"], int(unit.get("eval_attempts", 1000))
    substeps = teacher_substeps(unit, ctx)
    evals = 40.0 * len(objects)  # each teacher's final evaluation (1000 attempts) and the split
    budget = int(unit["env_steps_per_teacher"]) * len(objects)
    wall = int(ctx["deadline"].left() - evals - 60)  # the run's own start and final save inside the 60 s
    run, flags = new_run(unit, ctx)
    cmd = [sys.executable, "-m", "tacbpm.cli.train", "--preset", "teachers_spheres", "--teachers", ",".join(objects),
           "--env.scene.num-envs", str(unit["worlds"]), "--env.sim.substeps", str(substeps),
           "--agent.max-env-steps", str(budget), "--agent.max-wall-time", str(wall), *flags]  # fmt: skip
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    ckpt = latest_checkpoint(run)
    scalars = read_run_scalars(run)
    final = split_teachers(ckpt, out, ctx)
    rows, points = [], []
    for obj in objects:
        s = eval_protocol(out / f"teacher_{obj}.pt", obj, ctx["device"], attempts)
        steps = final["env_steps"] // len(objects)
        minutes = round(teacher_curve.minutes_at(scalars, final["iter"]), 3)
        rows.append({"object": obj, "env_steps": steps, "iteration": final["iter"], "train_min": minutes,
                     "summary": s, "substeps": substeps})  # fmt: skip
        points.append(curve_point(unit["name"], obj, final["iter"], steps, scalars, s))
    every = int(unit.get("curve_every", 0))
    for it in range(every - 1, final["iter"], every) if every else []:
        path = run / f"model_{it}.pt"
        if not path.is_file() or ctx["deadline"].left() < 30 * len(objects):
            continue
        tmp = ctx["work"] / f"curve_{it}"
        info = split_teachers(path, tmp, ctx)
        for obj in objects:
            s = eval_protocol(tmp / f"teacher_{obj}.pt", obj, ctx["device"], attempts)
            points.append(curve_point(unit["name"], obj, it, info["env_steps"] // len(objects), scalars, s))
    write_curve(out / "curve.csv", sorted(points, key=lambda p: (p["object"], p["iteration"])))
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    pack_run(run, out / "run.tar", logs=False)  # its configs: the logs (~15 MB a unit) do not land, nor come back
    short = ", ".join(f"{r['object']} {100 * r['summary']['success']:.1f} %" for r in rows)
    each = final["env_steps"] / len(objects) / 1e6
    return {
        "headline": f"{short} ({attempts} attempts each) after {each:.1f} M env steps each, {substeps} substeps",
        "result": {r["object"]: r["summary"]["success"] for r in rows},
    }


def split_teachers(ckpt: Path, out: Path, ctx: dict) -> dict:
    """``tools/zoo.py teachers``: the run checkpoint's teachers as slim ``teacher_<object>.pt`` files in ``out``."""
    from tacbpm.checkpoints import read_checkpoint

    sh([sys.executable, "tools/zoo.py", "teachers", str(ckpt), str(out)], ctx["log"])
    payload = read_checkpoint(ckpt)
    return {"iter": int(payload["iter"]), "env_steps": int(payload.get("env_steps", 0))}


def table_headline(rows: list[dict], method: str) -> str:
    """What a table's CSV rows say of ``method``, in words.

    Table IV (a row per method, object and command): per object the macro-average signed angle over the commands
    and the mean drop rate; Table III (a row per method): success per object; Table II (a row per case): its Avg.
    rows' success; Table V (a row per object): success and errors per object.
    """
    if not rows:
        return "no rows"
    if "command" in rows[0]:  # axis
        mine = [r for r in rows if r["method"] == method]
        parts = []
        for obj in dict.fromkeys(r["object"] for r in mine):
            per = [r for r in mine if r["object"] == obj]
            angle, drop = (fmean(float(r[k]) for r in per) for k in ("signed_angle", "drop"))
            parts.append(f"{obj} {angle:.1f} deg signed ({len(per)} commands), drop {100 * drop:.1f} %")
        return ", ".join(parts)
    if "method" in rows[0]:  # transfer
        row = next(r for r in rows if r["method"] == method)
        return ", ".join(
            f"{k[: -len('_success')]} {100 * float(v):.1f} %" for k, v in row.items() if k.endswith("_success") and v
        )
    label = "case" if "case" in rows[0] else "object"  # methods as columns: sphere-generalist, grasp
    picked = [r for r in rows if r[label].endswith("Avg.")] or rows
    key, errors = f"{method}_success", ((f"{method}_pos_err_cm", "cm"), (f"{method}_rot_err_deg", "deg"))
    return ", ".join(
        f"{r[label]} {100 * float(r[key]):.1f} %" + "".join(f", {float(r[k]):.1f} {u}" for k, u in errors if k in r)
        for r in picked
        if r[key]
    )


def run_prior(unit: dict, out: Path, ctx: dict) -> dict:
    """A latent prior distilled from the zoo's teachers (``tacbpm-distill``), evaluated with the protocol."""
    from tacbpm.checkpoints import read_checkpoint

    wall = int(ctx["deadline"].left() - float(unit.get("eval_seconds", 240)) - 60)
    run, flags = new_run(unit, ctx)
    cmd = [sys.executable, "-m", "tacbpm.cli.distill", "--preset", unit.get("preset", "distill_paper"),
           "--teachers", str(ROOT / unit["teachers"]), "--num-envs", str(unit["worlds"]),
           "--max-iterations", str(unit["iterations"]), "--distill.max-wall-time", str(wall), *flags]  # fmt: skip
    cmd += ["--no-tactile"] if unit.get("no_tactile") else []
    cmd += ["--model.tactile", unit["tactile"]] if unit.get("tactile") else []  # taxels: the grids too
    cmd += ["--only", unit["only"]] if unit.get("only") else []  # the single-scale prior: one teacher's worlds
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    landed = zoo_copy(unit, run / "prior.pt", ctx, out / "prior.pt")
    meta = read_checkpoint(landed)["meta"]
    rows = eval_table(unit, {unit["name"]: str(landed)}, out, ctx)
    pack_run(run, out / "run.tar", logs=False)
    return {
        "headline": f"{table_headline(rows, unit['name'])} after {meta['iteration'] + 1} distillation iterations",
        "result": {"iterations": meta["iteration"] + 1, "env_steps": meta["env_steps"]},
    }


def run_policy(unit: dict, out: Path, ctx: dict) -> dict:
    """A PPO policy (``tacbpm-train``), slimmed and evaluated on ``eval_objects``.

    A downstream variant (on the zoo's prior unless scratch) or, for a teacher unit (no variant), a teacher of its
    preset, trained while the call allows. A ``resumable`` unit trains over several calls: a call that ends before
    the unit's ``iterations`` lands its policy as it is, with the run's state (:func:`pack_state`), as ``partial``;
    the next call resumes that state (``tacbpm-train --resume``: weights, Adam, normalizers, RNG), until a call
    reaches the budget and the unit lands. ``iterations_per_call`` caps what one call adds.
    """
    from tacbpm.checkpoints import latest_checkpoint, read_checkpoint

    wall = int(ctx["deadline"].left() - float(unit.get("eval_seconds", 60)) - 60)
    state = RECORDS / unit["name"] / STATE
    if unit.get("resumable") and state.is_file():  # read from the tree (the device machine has no git)
        run = unpack_state(state, unit, ctx)
        done = int(read_checkpoint(latest_checkpoint(run))["iter"]) + 1
        cmd = [sys.executable, "-m", "tacbpm.cli.train", "--resume", str(run), "--max-iterations",
               str(call_budget(unit, done)), "--agent.max-wall-time", str(wall), "--no-progress"]  # fmt: skip
        cmd += [a for key in ("prior", "pretrained") if unit.get(key) for a in (f"--{key}", str(ROOT / unit[key]))]
    else:
        preset = unit.get("preset", "downstream_paper")  # null: the task's defaults (tiny CPU runs)
        run, flags = new_run(unit, ctx)
        cmd = [sys.executable, "-m", "tacbpm.cli.train", *(["--preset", preset] if preset else []),
               "--object", unit["object"], *(["--variant", unit["variant"]] if unit.get("variant") else []),
               "--num-envs", str(unit["worlds"]), "--max-iterations", str(call_budget(unit, 0)),
               "--agent.max-wall-time", str(wall), *flags]  # fmt: skip
        for key in ("prior", "pretrained"):  # the prior bundle, or the teacher the pretrained-actor baseline finetunes
            if unit.get(key):
                cmd += [f"--{key}", str(ROOT / unit[key])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    ckpt = latest_checkpoint(run)
    landed = zoo_copy(unit, ckpt, ctx, out / "policy.pt")
    method = unit.get("variant") or unit["kind"]
    rows = eval_table(unit, {method: str(landed)}, out, ctx)
    pack_run(run, out / "run.tar", logs=False)
    payload = read_checkpoint(ckpt)
    steps, iterations = int(payload.get("env_steps", 0)), int(payload["iter"]) + 1
    result = {"checkpoint": ckpt.name, "env_steps": steps, "iterations": iterations}
    if unit.get("resumable") and iterations < int(unit["iterations"]):
        pack_state(run, ckpt, out / STATE)
        headline = f"{table_headline(rows, method)} after {iterations} of {unit['iterations']} iterations"
        return {"status": "partial", "headline": f"{headline}; the next call continues", "result": result}
    return {"headline": table_headline(rows, method), "result": result}


def call_budget(unit: dict, done: int) -> int:
    """The iterations a call trains to: the unit's ``iterations``, at most ``iterations_per_call`` past ``done``."""
    per_call = unit.get("iterations_per_call")
    return min(int(unit["iterations"]), done + int(per_call)) if per_call else int(unit["iterations"])


def zoo_copy(unit: dict, source: Path, ctx: dict, out: Path) -> Path:
    """``source`` as the unit's zoo file, copied to ``out``; returns the file to evaluate.

    ``tools/zoo.py slim`` packs it (a downstream policy over its prior: :func:`tacbpm.checkpoints.slim_policy`'s
    ``base``). The zoo file is written into a zoo layout under the unit's work folder
    (``zoo/downstream/<unit>.pt`` beside ``zoo/priors/<prior>.pt``), where it finds its prior as it will in the
    repository: the unit evaluates the file it lands.
    """
    zoo = ctx["work"] / "zoo"
    path = zoo / zoo_file(unit)
    path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "tools/zoo.py", "slim", str(source), str(path)]
    if unit["kind"] == "downstream" and unit.get("prior"):
        prior = zoo / Path(unit["prior"]).relative_to("zoo")
        prior.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / unit["prior"], prior)
        cmd += ["--base", str(prior)]
    sh(cmd, ctx["log"])
    shutil.copy(path, out)
    return path


def run_eval(unit: dict, out: Path, ctx: dict) -> dict:
    """The zoo file its input unit landed (a prior or a policy), evaluated as its ``method`` on ``eval_objects``."""
    evaluated = f"zoo/{zoo_file(get_unit(ctx['spec'], unit['inputs'][0]))}"
    rows = eval_table(unit, {unit["method"]: str(ROOT / evaluated)}, out, ctx)
    return {"headline": table_headline(rows, unit["method"]), "result": {"evaluated": evaluated}}


def run_robustness(unit: dict, out: Path, ctx: dict) -> dict:
    """``tacbpm-eval --robustness`` of the zoo file its input unit landed, on its one ``eval_objects`` entry."""
    evaluated = f"zoo/{zoo_file(get_unit(ctx['spec'], unit['inputs'][0]))}"
    attempts = int(unit.get("eval_attempts", 1000))
    cmd = [sys.executable, "-m", "tacbpm.cli.eval", "--robustness", "--checkpoint", str(ROOT / evaluated),
           "--objects", unit["eval_objects"][0], "--episodes", str(attempts), "--num-envs", str(eval_worlds(attempts)),
           "--device", ctx["device"], "--out", str(out), "--name", "robustness"]  # fmt: skip
    if unit.get("perturbations"):
        cmd += ["--perturbations", ",".join(unit["perturbations"])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    with open(out / "robustness.csv", newline="") as f:
        cells = list(csv.DictReader(f))
    nominal = next(c for c in cells if c["perturbation"] == "nominal")
    worst = min(cells, key=lambda c: float(c["success"]))
    headline = (f"{100 * float(nominal['success']):.1f} % nominal; worst {worst['perturbation']} {worst['level']} "
                f"{worst['unit']}: {100 * float(worst['success']):.1f} % ({attempts} attempts a cell)")  # fmt: skip
    return {"headline": headline, "result": {"evaluated": evaluated, "cells": len(cells)}}


def run_smoke(unit: dict, out: Path, ctx: dict) -> dict:
    """``tools/gpu_smoke.py``: every stage of the product at tiny size, each under its own time-out.

    Lands ``smoke.json`` and ``smoke.md`` (a row per stage) only when every stage passed; a stage that failed
    makes the attempt ``failed`` (its table is in the call's log) and, as a ``gate``, holds the queue.
    """
    from tools.campaign.kinds import UNIT_KINDS  # the registry imports this module

    def echo(text: str) -> None:
        with open(ctx["log"], "a") as f:
            f.write(text if text.endswith("\n") else text + "\n")

    try:
        data = gpu_smoke.smoke(ctx["device"], ctx["work"], only=unit.get("stages"), jobs=int(unit.get("jobs", 4)),
                               deadline=ctx["deadline"].end - 20, echo=echo)  # fmt: skip
    except ValueError as e:  # stages the queue names that the tool does not have
        raise CampaignError(f"{unit['name']}: {e}") from None
    for name in UNIT_KINDS["smoke"].lands:
        shutil.copy(ctx["work"] / name, out / name)
    echo((out / "smoke.md").read_text())
    rows = data["stages"]
    failed = [r for r in rows if not r["ok"]]
    if failed:
        raise CampaignError(
            f"{len(failed)} of {len(rows)} stages failed: " + "; ".join(f"{r['stage']}: {r['problem']}" for r in failed)
        )
    return {"headline": smoke_headline(rows), "result": {r["stage"]: r["figures"] for r in rows}}


def smoke_headline(rows: list[dict]) -> str:
    """All stages passed, in how long, with the figures a reader wants first: parity, auto worlds, host syncs."""
    by = {r["stage"]: r["figures"] for r in rows}
    parts = [f"{len(rows)} of {len(rows)} stages passed ({sum(r['seconds'] for r in rows):.0f} stage-s)"]
    if "parity" in by and "cpu_success" in by["parity"]:
        p = by["parity"]
        parts.append(f"zoo teacher {100 * p['success']:.1f} % on CUDA vs {100 * p['cpu_success']:.1f} % on CPU")
    if "auto-envs" in by and "measured_mib" in by["auto-envs"]:
        a = by["auto-envs"]
        parts.append(f"auto {a['worlds']} worlds: {a['measured_mib']} MiB measured, {a['estimate_mib']} estimated")
    if "host-syncs" in by:
        syncs = by["host-syncs"].get("host_syncs_per_env_step", {})
        parts.append(f"host syncs per step {syncs.get('pads')} (pads), {syncs.get('taxels')} (taxels)")
    return "; ".join(parts)
