"""Running a unit on the GPU machine: the ``run`` command, its deadline, the commands it runs and what they share.

What each kind runs is in :mod:`tools.campaign.runners`; ``run`` picks it from the registry
(:data:`tools.campaign.kinds.UNIT_KINDS`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from tacbpm.runs import LOGS
from tools import cuda_kernels, teacher_curve
from tools.campaign.paths import KERNELS, MAX_FILES, REPO, ROOT, CampaignError
from tools.campaign.queue import estimates, get_unit, load_queue, missing_inputs
from tools.campaign.records import unit_records

CURVE_FIELDS = ("unit", "object", "iteration", "env_steps", "train_min", "attempts", "success", "success_ci")
"""The columns of a ``curve.csv``: one learning-curve point a row."""


class Deadline:
    """Seconds left of the call, from when the unit started."""

    def __init__(self, seconds: float) -> None:
        self.end = time.time() + seconds

    def left(self) -> float:
        """Seconds until the deadline (negative past it)."""
        return self.end - time.time()


def sh(cmd: list[str], log: Path, *, timeout: float | None = None) -> None:
    """Run ``cmd`` with its output appended to ``log`` (and echoed); a non-zero exit is a CampaignError."""
    print("+", " ".join(cmd), flush=True)
    with open(log, "a") as f:
        f.write("+ " + " ".join(cmd) + "\n")
        f.flush()
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                sys.stdout.write(line)
                f.write(line)
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise CampaignError(f"{cmd[2] if len(cmd) > 2 else cmd[0]} ran past {timeout:.0f} s") from None
    if proc.returncode:
        raise CampaignError(f"{' '.join(cmd[:4])} ... exited {proc.returncode} (see {log.name})")


def eval_protocol(checkpoint: Path, obj: str, device: str, attempts: int = 1000) -> dict:
    """``tacbpm-eval``'s summary of one checkpoint on one object (1000 attempts, SO(3), 0.2 rad, seed 0)."""
    from tacbpm.cli.eval import EvalArgs, evaluate_row

    args = EvalArgs(episodes=attempts, num_envs=min(attempts, 1000), device=device)
    return evaluate_row(str(checkpoint), obj, args, seed=0)


def curve_point(unit: str, obj: str, it: int, steps: int, scalars: dict, s: dict) -> dict:
    """One learning-curve point: iteration ``it`` (``steps`` env steps of this policy) and its evaluation ``s``."""
    return {
        "unit": unit, "object": obj, "iteration": it, "env_steps": steps,
        "train_min": round(teacher_curve.minutes_at(scalars, it), 3), "attempts": s["attempts"],
        "success": s["success"], "success_ci": s["success_ci"],
    }  # fmt: skip


def write_curve(path: Path, points: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        writer.writeheader()
        writer.writerows(points)


def new_run(unit: dict, ctx: dict) -> tuple[Path, list[str]]:
    """The unit's training run folder, and the flags (``--run-dir`` it, name, device, seed) every training takes.

    The folder is this tool's choice, ``<work>/runs/<stamp>_<unit>``, new at each start (a unit run again on the
    same machine trains afresh): the run is read where it was told to go, never searched for.
    """
    from tacbpm.runs import run_dir_name

    run = ctx["work"] / "runs" / run_dir_name(unit["name"])
    return run, ["--run-dir", str(run), "--name", unit["name"], "--device", ctx["device"], "--seed", "0",
                 "--no-progress"]  # fmt: skip


def pack_run(run: Path, path: Path, *, logs: bool) -> None:
    """A run folder's config segments (and with ``logs`` its MCAP logs) as one tar.

    The logs are :func:`~tacbpm.logging.mcap_log.repack`-ed: the same records in half the bytes.
    """
    from tacbpm.logging.mcap_log import repack
    from tacbpm.runs import pack, record_files

    with tempfile.TemporaryDirectory() as tmp:
        files = record_files(run, logs=logs)
        pack(path, [(p.name, repack(p, Path(tmp) / p.name) if p.suffix == ".mcap" else p) for p in files])


def eval_worlds(attempts: int, most: int = 8192) -> int:
    """Worlds that run ``attempts`` episodes in the fewest rounds of at most ``most`` worlds (the training's count).

    1024 attempts run once on 1024 worlds, not twice on 1000: the evaluation waits for every world's episodes of
    a round, so a second round doubles its time.
    """
    rounds = math.ceil(attempts / most)
    return math.ceil(attempts / rounds)


def eval_table(unit: dict, policies: dict[str, str], out: Path, ctx: dict) -> dict:
    """``tacbpm-eval --table <unit's table>`` of ``policies`` on the unit's ``eval_objects``; returns the CSV rows.

    ``policies`` maps a method to a checkpoint (or ``object:checkpoint|...``); the table goes to ``out``/table.md
    and .csv.
    """
    attempts = int(unit.get("eval_attempts", 1000))
    runs = ",".join(f"{m}={c}" for m, c in policies.items())
    cmd = [sys.executable, "-m", "tacbpm.cli.eval", "--table", unit.get("table", "transfer"), "--runs", runs,
           "--episodes", str(attempts), "--num-envs", str(eval_worlds(attempts)), "--device", ctx["device"],
           "--out", str(out), "--name", "table"]  # fmt: skip
    if unit.get("eval_objects"):
        cmd += ["--objects", ",".join(unit["eval_objects"])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    with open(out / "table.csv", newline="") as f:
        return list(csv.DictReader(f))


def pack_state(run: Path, checkpoint: Path, path: Path) -> None:
    """What a resumed call needs of a run, as one tar: its config segments and its newest checkpoint, whole."""
    from tacbpm.runs import pack, record_files

    pack(path, [(p.name, p) for p in [*record_files(run, logs=False), checkpoint]])


def unpack_state(state: Path, unit: dict, ctx: dict) -> Path:
    """A landed ``state.tar`` as a run folder under the call's work folder (for ``--resume``); returns the folder."""
    from tacbpm.runs import run_dir_name, unpack

    run = ctx["work"] / "runs" / run_dir_name(unit["name"])
    run.mkdir(parents=True)
    try:
        unpack(state, run)
    except ValueError as err:
        raise CampaignError(str(err)) from None
    print(f"resuming {unit['name']} from {state.relative_to(ROOT)}")
    return run


def run(args: argparse.Namespace) -> int:
    from tools.campaign.kinds import UNIT_KINDS  # the registry imports what imports this module

    spec = load_queue()
    unit = get_unit(spec, args.unit)
    minutes = estimates(spec, unit_records(spec))[unit["name"]]
    if args.minutes_left is not None and args.minutes_left < minutes:
        raise CampaignError(
            f"{unit['name']} needs about {minutes:.1f} GPU minutes; the caller has {args.minutes_left}: not started"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if any(out.iterdir()):
        raise CampaignError(f"--out {out} is not empty: a unit's output folder holds only what it lands")
    missing = missing_inputs(unit)
    if missing:
        raise CampaignError(f"{unit['name']} needs {missing}: land the units that make them first (`next` says which)")
    import torch

    from tacbpm.memory import device_card

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise CampaignError(f"--device {args.device}: no CUDA device here")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    seconds = min(float(spec["call_seconds"]), args.seconds or float(spec["call_seconds"]))
    if args.call_start:  # the call's own time: what staging and earlier units in it took is not the unit's
        seconds -= max(0.0, time.time() - args.call_start)
    ctx = {"device": args.device, "commit": args.commit, "work": work / unit["name"], "log": out / "log.txt",
           "deadline": Deadline(seconds), "root": work, "spec": spec}  # fmt: skip
    ctx["work"].mkdir(parents=True, exist_ok=True)
    start = time.time()
    record = {"unit": unit["name"], "kind": unit["kind"], "commit": args.commit, "card": device_card(args.device),
              "device": args.device, "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "command": f"python -m tools.campaign run {unit['name']} --commit {args.commit}",
              "estimate_minutes": round(minutes, 2)}  # fmt: skip
    try:
        record |= {"status": "landed", **UNIT_KINDS[unit["kind"]].run(unit, out, ctx)}
    except CampaignError as e:
        record |= {"status": "failed", "headline": str(e)}
    record["gpu_minutes"] = round((time.time() - start) / 60, 2)
    record |= call_timing(ctx["work"], ctx["log"], call_start=args.call_start or start, unit_start=start)
    if args.device.startswith("cuda") and len([p for p in out.rglob("*") if p.is_file()]) + 2 <= MAX_FILES:
        record["harvested_modules"] = cuda_kernels.harvest(warp_cache(), start, out / KERNELS)
    (out / "unit.json").write_text(json.dumps(record, indent=1))
    files = [p for p in out.rglob("*") if p.is_file()]
    if len(files) > MAX_FILES:
        raise CampaignError(f"{unit['name']} wrote {len(files)} files to --out; a call brings back {MAX_FILES}")
    print(f"{unit['name']}: {record['status']}: {record['headline']} ({record['gpu_minutes']} GPU min)")
    return 0 if record["status"] in ("landed", "partial") else 1


def warp_cache() -> Path:
    """This process's Warp kernel cache (``$WARP_CACHE_PATH/<Warp version>``), where the units' children compile."""
    import warp as wp

    wp.config.quiet = True
    wp.init()
    return Path(wp.config.kernel_cache_dir)


def call_timing(work: Path, log: Path, *, call_start: float, unit_start: float) -> dict:
    """When the call's first training iteration ended, and which Warp modules the call compiled on the device.

    ``first_step_s``: seconds from the call's start (``--call-start``: staging and imports included) to the first
    scalar any run under ``work`` logged since the unit started (``None``: the unit trains nothing; an earlier
    call's runs on the same machine do not count); ``unit_start_s``: to the unit's own
    start; ``compiled_modules``: the modules Warp's load lines in ``log`` say it compiled rather than loaded from
    the kernel cache (``tools/cuda_kernels.py`` should cover every one).
    """
    from tacbpm.logging.mcap_log import first_scalar_time

    firsts = [t for p in sorted(work.rglob(LOGS)) if (t := first_scalar_time(p)) is not None and t >= unit_start]
    text = log.read_text(errors="replace") if log.is_file() else ""
    return {
        "first_step_s": round(min(firsts) - call_start, 1) if firsts else None,
        "unit_start_s": round(unit_start - call_start, 1),
        "compiled_modules": cuda_kernels.compiled_modules(text),
    }
