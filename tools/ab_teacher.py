"""Teacher A/B runs: config variants trained back to back at one env-step budget, evaluated, one row each.

Each variant is evaluated with the protocol (1000 attempts, SO(3), 0.2 rad) and gets one row of a Markdown
table; the whole thing is resumable.

Variants come from a YAML file (``cfg/ab/teachers.yaml``): a base ``tacbpm-train`` preset, an object, the
env-step budget and, per variant, the env/agent overrides merged over the preset. Each variant trains in
``<root>/<variant>/run/`` (``tacbpm-train --run-dir``) and is evaluated once its budget is spent; a call that
runs out of ``--max-seconds`` stops the training at a checkpoint and the next call resumes it (``tacbpm-train
--resume``). Finished rows live in ``<root>/rows.jsonl``; every call rewrites ``<out>/teachers.md`` from them,
and copies each newly finished variant's run (config, log, checkpoints) to ``<out>/<variant>.tar``.

    python -m tools.ab_teacher --device cuda:0 --root /tmp/ab --out $OUT --max-seconds 540 --commit abc1234
    python -m tools.ab_teacher --only recipe,no-dist-inv ...            # a subset, in this order
    python -m tools.ab_teacher --checkpoint-row 2c4b137=teacher.pt --device cpu --root results/ab --out results/ab
    python -m tools.ab_teacher --render --root results/ab --out results/ab      # the table from rows.jsonl

Every call also writes ``<out>/ab_state.tar``: the rows, the presets and each variant's config, log and newest
checkpoint, enough for ``--state ab_state.tar`` to go on from there on a fresh machine (a GPU lease that ended).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from tacbpm.config_io import load_yaml
from tacbpm.memory import device_card

REPO = Path(__file__).resolve().parents[1]
RUN = "run"
"""Each variant's run folder inside ``<root>/<variant>/``, named by this tool (``tacbpm-train --run-dir``)."""
COLUMNS = (
    "variant",
    "commit",
    "card",
    "eval on",
    "env steps",
    "train min",
    "success [%]",
    "Wilson 95 %",
    "Steps†",
    "drop [%]",
    "overrides (or what the row is)",
)


def variant_run(vroot: Path) -> Path | None:
    """The variant's run folder (``<vroot>/run``, given to ``tacbpm-train --run-dir``) once it holds a checkpoint."""
    run = vroot / RUN
    from tacbpm.runs import has_checkpoint

    return run if has_checkpoint(run) else None


def train_seconds(scalars: dict[str, dict[int, float]]) -> float:
    """Collection + update time [s] summed over the logged iterations."""
    return sum(scalars.get("Perf/collection_time", {}).values()) + sum(scalars.get("Perf/learning_time", {}).values())


def run_progress(run: Path) -> tuple[int, float]:
    """(env steps of the newest checkpoint, training seconds: collection + update time summed over iterations)."""
    from tacbpm.checkpoints import latest_checkpoint, read_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars

    steps = int(read_checkpoint(latest_checkpoint(run)).get("env_steps", 0))
    return steps, train_seconds(read_run_scalars(run))


def evaluate(checkpoint: Path, spec: dict, device: str) -> dict:
    """The protocol's summary of ``checkpoint`` on the variants' object (``tacbpm-eval``'s row, seed 0)."""
    from tacbpm.cli.eval import EvalArgs, evaluate_row

    args = EvalArgs(episodes=spec["eval_episodes"], num_envs=spec["eval_envs"], device=device)
    return evaluate_row(str(checkpoint), spec["object"], args, seed=0)


def checkpoint_row(name: str, path: Path, spec: dict, args: argparse.Namespace, commit: str) -> dict:
    """A row for an existing checkpoint (e.g. an earlier commit's teacher): evaluated here, trained elsewhere.

    Training seconds come from the MCAP log beside it (``<stem>.mcap``) when there is one.
    """
    from tacbpm.checkpoints import read_checkpoint
    from tacbpm.logging.mcap_log import read_scalars

    payload = read_checkpoint(path)
    log = path.with_suffix(".mcap")
    seconds = train_seconds(read_scalars(log)) if log.is_file() else 0.0
    return {
        "variant": name,
        "commit": commit,
        "card": args.row_card,
        "eval_card": device_card(args.device),
        "env_steps": int(payload.get("env_steps", 0)),
        "train_seconds": seconds,
        "summary": evaluate(path, spec, args.device),
        "overrides": {},
        "note": f"checkpoint {path.name}, trained with its own commit's config",
    }


def train(variant: str, spec: dict, overrides: dict, vroot: Path, args: argparse.Namespace, seconds: float) -> None:
    """Train (or continue) one variant for at most ``seconds`` of wall time, in a subprocess like a user would."""
    run = variant_run(vroot)
    cmd = [sys.executable, "-m", "tacbpm.cli.train"]
    if run is not None:
        cmd += ["--resume", str(run)]
    else:
        from tacbpm.config_io import deep_merge, read_preset, to_yaml

        preset = deep_merge(read_preset(spec["preset"]), overrides)
        preset_file = vroot / "preset.yaml"
        vroot.mkdir(parents=True, exist_ok=True)
        preset_file.write_text(to_yaml(preset, sort_keys=False))
        cmd += ["--preset", str(preset_file), "--object", spec["object"], "--device", args.device]
        cmd += ["--run-dir", str(vroot / RUN), "--name", variant, "--seed", str(args.seed)]
        cmd += ["--agent.max-env-steps", str(int(spec["env_steps"]))]
    cmd += ["--agent.max-wall-time", str(int(seconds)), "--no-progress"]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, check=True)


def write_table(rows: list[dict], path: Path, spec: dict) -> None:
    lines = [
        f"# Teacher A/B: {spec['object']}, {int(spec['env_steps']):,} env steps per variant",
        "",
        "Each row: `tacbpm-train` with the base preset "
        f"`{spec['preset']}` plus the variant's overrides, then `tacbpm-eval` ({spec['eval_episodes']} attempts,",
        "goals uniform on SO(3), success within 0.2 rad, 100-step cap); success ± the paper's 95 % normal interval.",
        "`train min`: collection + update time summed over iterations. Made by `tools/ab_teacher.py`.",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        s = r["summary"]
        cells = [
            r["variant"],
            r["commit"],
            r["card"],
            r["eval_card"],
            f"{r['env_steps'] / 1e6:.1f} M",
            f"{r['train_seconds'] / 60:.1f}",
            f"{100 * s['success']:.1f} ± {100 * s['success_ci']:.1f}",
            f"{100 * s['success_wilson_low']:.1f}–{100 * s['success_wilson_high']:.1f}",
            f"{s['steps']:.1f}",
            f"{100 * s['drop']:.1f}",
            r.get("note") or (f"`{json.dumps(r['overrides'])}`" if r["overrides"] else "—"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def load_rows(root: Path) -> list[dict]:
    path = root / "rows.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def add_row(root: Path, row: dict) -> None:
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "rows.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")


def pack(run: Path, out: Path, variant: str, keep_every: int) -> None:
    """The run's config, logs and every ``keep_every``-th checkpoint (plus the last) as ``<out>/<variant>.tar``.

    The checkpoints go without their optimizer state (a third of the size: what evaluation and the learning
    curve need; the newest full checkpoint travels in ``ab_state.tar``).
    """
    from tacbpm.checkpoints import run_checkpoints
    from tacbpm.runs import pack, record_files
    from tools.run_state import slim_checkpoint

    ckpts = run_checkpoints(run)
    keep = [p for it, p in ckpts if (it + 1) % keep_every == 0] + [p for _, p in ckpts[-1:]]
    members = [(f"{variant}/{p.name}", p) for p in record_files(run)]
    pack(out / f"{variant}.tar", members + [(f"{variant}/{p.name}", slim_checkpoint(p)) for p in dict.fromkeys(keep)])


def save_state(root: Path, path: Path) -> None:
    """The rows, the presets and each unfinished variant's config, logs and newest checkpoint, as one tar.

    Finished variants travel as their rows (and ``<variant>.tar``), so the tar stays at one full checkpoint
    (~8 MB for a teacher) per variant in progress. Written atomically.
    """
    from tacbpm.checkpoints import latest_checkpoint
    from tacbpm.runs import pack, record_files

    finished = {r["variant"] for r in load_rows(root)}
    files = list(root.glob("rows.jsonl")) + list(root.glob("*/preset.yaml"))
    for vroot in sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []:
        run = variant_run(vroot)
        if run is not None and vroot.name not in finished:
            files += [*record_files(run), latest_checkpoint(run)]
    pack(path, [(str(f.relative_to(root)), f) for f in files])


def restore_state(path: Path, root: Path) -> int:
    """Unpack ``save_state``'s tar into ``root``, keeping every file that is already there; returns files added."""
    from tacbpm.runs import unpack

    return len(unpack(path, root, keep_existing=True))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default=str(REPO / "cfg" / "ab" / "teachers.yaml"))
    parser.add_argument("--only", default="", help="comma list of variants to run, in this order (default: all)")
    parser.add_argument("--device", default="cuda:0")
    parser.add_argument("--root", default="runs/ab", help="run folders and rows.jsonl (keep it across calls)")
    parser.add_argument("--out", default="results/ab", help="where teachers.md and the run tarballs go")
    parser.add_argument("--max-seconds", type=float, default=0.0, help="wall-time budget of this call (0: none)")
    parser.add_argument("--eval-reserve", type=float, default=90.0, help="seconds kept for each evaluation")
    parser.add_argument("--commit", default=None, help="commit to record (default: git rev-parse --short HEAD)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep-every", type=int, default=100, help="checkpoints kept in the tarballs (iterations)")
    parser.add_argument("--checkpoint-row", default=None, help="NAME=CKPT: evaluate an existing checkpoint as a row")
    parser.add_argument("--row-card", default="?", help="the card --checkpoint-row was trained on")
    parser.add_argument("--render", action="store_true", help="only rewrite <out>/teachers.md from <root>/rows.jsonl")
    parser.add_argument("--state", default=None, help="an ab_state.tar of an earlier call to go on from")
    args = parser.parse_args()
    start = time.time()
    spec = load_yaml(args.variants)
    root, out = Path(args.root), Path(args.out)
    if args.state and Path(args.state).is_file():
        print(f"{args.state}: {restore_state(Path(args.state), root)} files restored into {root}")
    commit = (
        args.commit
        or subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
    )
    rows = load_rows(root)
    done = {r["variant"] for r in rows}
    if args.checkpoint_row:
        name, path = args.checkpoint_row.split("=", 1)
        rows.append(checkpoint_row(name, Path(path), spec, args, commit))
        add_row(root, rows[-1])
    if args.render or (args.checkpoint_row and not args.only):
        names = []  # only the table (and the checkpoint's row)
    else:
        names = [n for n in (args.only.split(",") if args.only else spec["variants"]) if n]
    unknown = [n for n in names if n not in spec["variants"]]
    if unknown:
        print(f"unknown variant(s) {unknown}; the file has {list(spec['variants'])}", file=sys.stderr)
        return 2
    for name in names:
        if name in done:
            continue
        vroot = root / name
        overrides = spec["variants"][name] or {}
        left = args.max_seconds - (time.time() - start) - args.eval_reserve if args.max_seconds else 1e9
        run = variant_run(vroot)
        steps = run_progress(run)[0] if run else 0
        if steps < int(spec["env_steps"]):
            if left < 60:
                print(f"{name}: {left:.0f} s left in this call, not enough to train; run again to continue")
                break
            train(name, spec, overrides, vroot, args, left)
            save_state(root, out / "ab_state.tar")
            run = variant_run(vroot)
            steps = run_progress(run)[0]
        if steps < int(spec["env_steps"]):
            print(f"{name}: {steps:,} of {int(spec['env_steps']):,} env steps; run again to continue")
            break
        from tacbpm.checkpoints import latest_checkpoint

        steps, seconds = run_progress(run)
        summary = evaluate(latest_checkpoint(run), spec, args.device)
        row = {
            "variant": name,
            "commit": commit,
            "card": device_card(args.device),
            "eval_card": device_card(args.device),
            "env_steps": steps,
            "train_seconds": seconds,
            "summary": summary,
            "overrides": overrides,
        }
        add_row(root, row)
        rows.append(row)
        print(f"{name}: success {100 * summary['success']:.1f} % after {steps:,} env steps ({seconds / 60:.1f} min)")
        pack(run, out, name, args.keep_every)
        write_table(rows, out / "teachers.md", spec)
    write_table(rows, out / "teachers.md", spec)
    if not args.render:
        save_state(root, out / "ab_state.tar")
    (out / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
