"""The model zoo: GPU-trained policies, small enough to commit, with where each came from and how it scored.

``add`` writes ``zoo/<name>.pt`` from a PPO checkpoint: the actor only (no critic, no optimizer state), its MLP
weights in float16 and its normalizer in float32, with the checkpoint's config, signature and environment
state, so that ``tacbpm-eval``, ``tacbpm-play`` (and, for downstream policies, ``tacbpm-export``) take it as
they take the original. It
adds (or replaces) the policy's entry in ``zoo/manifest.yaml``: file, task, object, training command, commit,
card, training minutes, env steps, and the evaluation figure with the command that produced it.

    python tools/zoo.py add teacher_sphere_0.5 results/ab/recipe/model_350.pt --object sphere_0.5 \
        --commit d0ef2e2 --card "NVIDIA H100 80GB HBM3" --ab-row results/ab/rows.jsonl:recipe

``teachers`` writes the teachers of an eight-teacher run checkpoint (``model_<it>.pt``, any iteration; or a
folder of ``teacher_<object>.pt`` files) as slim ``<dir>/teacher_<object>.pt`` files (a few hundred kB each),
which ``tacbpm-eval --runs teachers=<dir>``, ``tacbpm-pipeline --teachers <dir>`` and
``tools/teacher_curve.py`` take:

    python tools/zoo.py teachers runs/InHandAnyPose/<run>_teachers/model_199.pt runs/curve/it199

``eval`` evaluates every policy the manifest holds on its object, in one ``tacbpm-eval`` table (``--out``/zoo.md;
a CPU check that the zoo still works, next to each entry's GPU figure in the manifest):

    python tools/zoo.py eval --episodes 32 --num-envs 32 --out runs/zoo
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import torch
import yaml

from tacbpm.cli._run import load_yaml

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "zoo"
KEEP = ("kind", "teacher", "iter", "env_steps", "config", "signature", "obs_groups", "actor_cfg", "env_state")


def slim(payload: dict) -> dict:
    """The actor of a PPO checkpoint, MLP weights in float16 (normalizer statistics stay float32)."""
    if payload.get("kind") != "ppo":
        raise SystemExit(f"not a single-policy PPO checkpoint (kind {payload.get('kind')!r})")
    actor = {
        k: v.half() if k.startswith("mlp.") and v.is_floating_point() else v
        for k, v in payload["actor_state_dict"].items()
    }
    return {**{k: payload[k] for k in KEEP if k in payload}, "actor_state_dict": actor, "zoo": True}


def ab_row(spec: str) -> dict:
    """``rows.jsonl:variant`` -> that A/B row."""
    path, _, variant = spec.rpartition(":")
    for line in Path(path).read_text().splitlines():
        row = json.loads(line) if line.strip() else {}
        if row.get("variant") == variant:
            return row
    raise SystemExit(f"{path} has no row '{variant}'")


def add(args: argparse.Namespace) -> None:
    payload = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    ZOO.mkdir(exist_ok=True)
    out = ZOO / f"{args.name}.pt"
    torch.save(slim(payload), out)
    config = payload.get("config", {})
    first = Path(args.checkpoint).parent / "config.yaml"  # the run's first segment: how it was started
    command = load_yaml(first).get("command") if first.is_file() else config.get("command")
    entry = {
        "file": out.name,
        "task": config.get("task"),
        "object": args.object,
        "kind": "teacher" if not config.get("variant") else config["variant"],
        "train_command": command,
        "commit": args.commit,
        "card": args.card,
        "env_steps": int(payload.get("env_steps", 0)),
    }
    if args.ab_row:
        row = ab_row(args.ab_row)
        s = row["summary"]
        entry["train_minutes"] = round(row["train_seconds"] / 60, 1)
        command = f"tools/ab_teacher.py (cfg/ab/teachers.yaml variant {row['variant']}), seed 0"
        entry["eval"] = eval_entry(s, on=row["eval_card"], command=command)
    manifest_path = update_manifest({args.name: entry})
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and its entry in {manifest_path}")


def eval_entry(summary: dict, *, on: str, command: str) -> dict:
    """A manifest's ``eval`` entry from a protocol summary: the figure, its intervals, the card and the command."""
    s = summary
    return {
        "attempts": s["attempts"],
        "success": s["success"],
        "success_ci": s["success_ci"],
        "wilson_95": [s["success_wilson_low"], s["success_wilson_high"]],
        "steps": s["steps"],
        "drop": s["drop"],
        "on": on,
        "command": command,
    }


def update_manifest(entries: dict[str, dict], zoo: Path = ZOO) -> Path:
    """Add (or replace) ``entries`` in ``<zoo>/manifest.yaml``; returns its path."""
    path = zoo / "manifest.yaml"
    manifest = (yaml.safe_load(path.read_text()) if path.is_file() else None) or {}
    manifest.update(entries)
    header = "# The zoo's policies (tools/zoo.py add): where each came from and how it scored.\n"
    path.write_text(header + yaml.safe_dump(manifest, sort_keys=True))
    return path


def teachers(args: argparse.Namespace) -> None:
    from tacbpm.runners.multi_teacher_runner import split_checkpoint

    source = Path(args.checkpoint)
    if source.is_dir():  # a folder of teacher_<object>.pt files (a run's, full size)
        files = sorted(source.glob("teacher_*.pt"))
        if not files:
            raise SystemExit(f"{source}: no teacher_<object>.pt files")
        split = {f.stem.removeprefix("teacher_"): torch.load(f, map_location="cpu", weights_only=False) for f in files}
        payload = next(iter(split.values()))
    else:
        payload = torch.load(source, map_location="cpu", weights_only=False)
        try:
            split = split_checkpoint(payload, optimizer=False)
        except ValueError as e:
            raise SystemExit(f"{args.checkpoint}: {e}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, teacher in split.items():
        torch.save(slim(teacher), out / f"teacher_{name}.pt")
    print(f"wrote {len(split)} teachers of iteration {payload['iter']} to {out}")


def evaluate_zoo(args: argparse.Namespace) -> int:
    from tacbpm.cli import eval as eval_cli

    manifest = yaml.safe_load((ZOO / "manifest.yaml").read_text()) or {}
    in_hand = {n: e for n, e in sorted(manifest.items()) if e.get("task") == "InHandAnyPose"}
    if not in_hand:
        raise SystemExit("zoo/manifest.yaml holds no InHandAnyPose policy")
    runs = ",".join(f"{n}={e['object']}:{os.path.relpath(ZOO / e['file'])}" for n, e in in_hand.items())
    objects = ",".join(dict.fromkeys(e["object"] for e in in_hand.values()))
    argv = ["--table", "transfer", "--runs", runs, "--objects", objects, "--episodes", str(args.episodes),
            "--num-envs", str(args.num_envs), "--device", args.device, "--out", args.out, "--name", "zoo"]  # fmt: skip
    return eval_cli.main(argv)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("add", help="add a PPO checkpoint to zoo/")
    p.add_argument("name")
    p.add_argument("checkpoint")
    p.add_argument("--object", required=True, help="the object it was trained and evaluated on")
    p.add_argument("--commit", required=True, help="the commit that trained it")
    p.add_argument("--card", required=True, help="the GPU that trained it")
    p.add_argument("--ab-row", default=None, help="rows.jsonl:variant with its training time and evaluation")
    p = sub.add_parser("teachers", help="an eight-teacher run checkpoint as slim teacher_<object>.pt files")
    p.add_argument("checkpoint", help="model_<it>.pt of an eight-teacher run, or a folder of teacher_<object>.pt")
    p.add_argument("out", help="folder for the teacher_<object>.pt files")
    p = sub.add_parser("slim", help="a PPO checkpoint as a slim file (actor only, fp16 MLP weights)")
    p.add_argument("checkpoint")
    p.add_argument("out")
    p = sub.add_parser("eval", help="evaluate every in-hand policy of the zoo on its object (one table)")
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="runs/zoo")
    args = parser.parse_args()
    if args.cmd == "eval":
        return evaluate_zoo(args)
    if args.cmd == "slim":
        torch.save(slim(torch.load(args.checkpoint, map_location="cpu", weights_only=False)), args.out)
        return 0
    {"add": add, "teachers": teachers}[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
