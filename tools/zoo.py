"""The model zoo: GPU-trained policies, small enough to commit, with where each came from and how it scored.

``add`` writes ``zoo/<name>.pt`` from a PPO checkpoint: the actor only (no critic, no optimizer state), its layer
weights as int8 with a float32 scale per row, biases in float16, normalizer in float32
(:func:`tacbpm.checkpoints.pack_layers`; read back as float32), with the checkpoint's config, signature and environment
state, so that ``tacbpm-eval``, ``tacbpm-play`` (and, for downstream policies, ``tacbpm-export``) take it as
they take the original. It
adds (or replaces) the policy's entry in ``zoo/manifest.yaml``: file, task, object, training command, commit,
card, training minutes, env steps, the file's SHA-256, and the evaluation figure with the command that produced it.
``add`` refuses an object not in the catalog, a commit that is not one of this repository's (a hash, not a ref
name such as ``HEAD``), a card that is not a GPU's name, and a checkpoint that does not load.

    python tools/zoo.py add teacher_sphere_0.5 results/ab/recipe/model_350.pt --object sphere_0.5 \
        --commit d0ef2e2 --card "NVIDIA H100 80GB HBM3" --ab-row results/ab/rows.jsonl:recipe

``teachers`` writes the teachers of an eight-teacher run checkpoint (``model_<it>.pt``, any iteration; or a
folder of ``teacher_<object>.pt`` files) as slim ``<dir>/teacher_<object>.pt`` files (a few hundred kB each),
which ``tacbpm-eval --runs teachers=<dir>``, ``tacbpm-pipeline --teachers <dir>`` and
``tools/teacher_curve.py`` take:

    python tools/zoo.py teachers runs/InHandAnyPose/<run>_teachers/model_199.pt runs/curve/it199

``slim`` writes one checkpoint's zoo file without an entry (the campaign's units do): a PPO policy's actor or a
prior bundle, packed; with ``--base`` a downstream policy stores only what it learned over the prior bundle it was
trained on (given where it will sit beside OUT; :func:`tacbpm.checkpoints.slim_policy`):

    python tools/zoo.py slim runs/InHandAnyPose/<run>/model_199.pt zoo/downstream/x.pt --base zoo/priors/prior.pt

``compare`` checks what packing does to a policy: the checkpoint and its zoo file, each evaluated with the
protocol from the same seed, and the largest and mean gap between their actions on the states the checkpoint's
policy visits (joint targets normalized to [-1, 1]):

    python tools/zoo.py compare results/ab/recipe/model_350.pt --object sphere_0.5 --episodes 512 --num-envs 512

``eval`` evaluates every policy the manifest holds on its object, in one ``tacbpm-eval`` table (``--out``/zoo.md;
a CPU check that the zoo still works, next to each entry's GPU figure in the manifest):

    python tools/zoo.py eval --episodes 32 --num-envs 32 --out runs/zoo

``eval`` and ``add`` first check every entry's file against the SHA-256 its entry records (entries from before
the manifest held them go unchecked), and refuse a file that does not match; a malformed manifest, a file that
does not load or a bad argument is one line, ``zoo.py: error: ...``, and exit 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from collections.abc import Collection
from pathlib import Path

import yaml

from tacbpm import zoo as zoo_lib
from tacbpm.checkpoints import BUNDLE_FORMAT, read_checkpoint, slim_bundle, slim_policy
from tacbpm.config_io import load_yaml
from tacbpm.files import atomic_save, atomic_write, describe_os_error, file_sha256
from tacbpm.zoo import ZooError  # refused input; main() prints it as one line and exits 2

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "zoo"
COMMIT_RE = re.compile(r"[0-9a-f]{7,40}")
"""A commit as ``git rev-parse --short`` writes it: 7 to 40 lowercase hex digits."""
SUMMARY_KEYS = ("attempts", "success", "success_ci", "success_wilson_low", "success_wilson_high", "steps", "drop")
"""The protocol summary's figures an ``eval`` entry holds."""
HEADER = "# The zoo's policies (tools/zoo.py add): where each came from and how it scored.\n"


# ------------------------------------------------------------------------------------------------ checks


def commit_problem(commit: object, repo: Path) -> str | None:
    """Why ``commit`` is not a commit of the git repository ``repo`` (as a hash, not a ref name), or ``None``."""
    if not isinstance(commit, str) or not COMMIT_RE.fullmatch(commit):
        return f"{commit!r} is not a commit hash (7 to 40 hex digits, not a ref name such as HEAD or a branch)"
    done = subprocess.run(
        ["git", "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}"], cwd=repo, capture_output=True, text=True
    )
    if done.returncode or not done.stdout.strip().startswith(commit):  # a branch named like a hash resolves elsewhere
        return f"{commit!r} is not a commit in this repository ({repo})"
    return None


CARD_RE = re.compile(
    r"NVIDIA(?: [A-Za-z][A-Za-z0-9\-]*)*? (?:[A-Z]{1,4}\d{1,4}[A-Za-z0-9\-]*|\d{3,4}|TITAN)"
    r"(?: [A-Za-z0-9][A-Za-z0-9\-]*)*(?: MIG \d+g\.\d+gb)?"
)
"""An NVIDIA GPU's name as ``torch.cuda.get_device_name`` gives it: ``NVIDIA``, then words of which one is a model
(``H100 80GB HBM3``, ``A100-SXM4-80GB``, ``GeForce RTX 4090``, ``L40S``, ``TITAN RTX``), single spaces, nothing
around it, and a MIG slice's profile where it is one (``NVIDIA H100 80GB HBM3 MIG 1g.10gb``)."""


def card_problem(card: object) -> str | None:
    """Why ``card`` is not a GPU's name as ``torch.cuda.get_device_name`` gives it (``NVIDIA <model>``), or ``None``."""
    if isinstance(card, str) and CARD_RE.fullmatch(card):
        return None
    return (
        f"card {card!r} is not an NVIDIA GPU's name as the device reports it (torch.cuda.get_device_name(), e.g. "
        "'NVIDIA H100 80GB HBM3': a model number, single spaces, none around it)"
    )


def card_slug(card: str) -> str:
    """The model of a GPU's name in lower case, for file names: ``NVIDIA H100 80GB HBM3`` -> ``h100``."""
    words = card.split(" MIG ")[0].split()[1:]
    model = next((w for w in words if re.search(r"\d", w)), None)
    if model is None:  # TITAN RTX: no number
        return "-".join(words).lower()
    return re.match(r"[A-Za-z]*\d+[A-Za-z]*", model).group(0).lower()


def load_checkpoint(path: str | Path) -> dict:
    """A checkpoint, read whole; one that is missing, truncated or corrupt is a ZooError naming it."""
    try:
        return read_checkpoint(path)
    except (FileNotFoundError, ValueError) as e:
        raise ZooError(str(e)) from None


# ---------------------------------------------------------------------------------------------- the manifest


def read_manifest(zoo: Path | None = None) -> dict[str, dict]:
    """The checkout's manifest (:func:`tacbpm.zoo.read_manifest`), by default that of ``ZOO``."""
    return zoo_lib.read_manifest(zoo or ZOO)


def verify_files(manifest: dict[str, dict], zoo: Path | None = None, *, skip: Collection[str] = ()) -> None:
    """:func:`tacbpm.zoo.verify_files` on the checkout's zoo by default."""
    zoo_lib.verify_files(manifest, zoo or ZOO, skip=skip)


def manifest_with(entries: dict[str, dict], zoo: Path | None = None) -> str:
    """The text of ``<zoo>/manifest.yaml`` with ``entries`` added (or replacing theirs).

    An entry without ``sha256`` gets its file's, read from the zoo (a lander that has not copied the file yet
    gives it).
    """
    zoo = zoo or ZOO
    manifest = read_manifest(zoo)
    for name, entry in entries.items():
        manifest[name] = entry if "sha256" in entry else {**entry, "sha256": file_sha256(zoo / entry["file"])}
    return HEADER + yaml.safe_dump(manifest, sort_keys=True)


def slim(payload: dict, *, source: str | Path = "checkpoint", out: Path | None = None, base: str | None = None) -> dict:
    """A checkpoint as its zoo file; a refusal is a ZooError.

    :func:`~tacbpm.checkpoints.slim_bundle` of a prior bundle, else :func:`~tacbpm.checkpoints.slim_policy` (over
    the prior bundle ``base``, referenced from ``out``'s folder, when given).
    """
    try:
        if payload.get("format") == BUNDLE_FORMAT:
            if base:
                raise ValueError(f"--base {base}: a prior bundle is stored whole")
            return slim_bundle(payload, source=source)
        ref = None
        if base:
            where = Path(base).resolve()
            rel = os.path.relpath(where, Path(out).resolve().parent) if out is not None else where.name
            ref = (load_checkpoint(where), {"file": Path(rel).as_posix(), "sha256": file_sha256(where)})
        return slim_policy(payload, source=source, base=ref)
    except ValueError as e:
        raise ZooError(str(e)) from None


def ab_row(spec: str) -> dict:
    """``rows.jsonl:variant`` -> that A/B row."""
    path, _, variant = spec.rpartition(":")
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise ZooError(f"--ab-row {spec}: {describe_os_error(e)}") from None
    for number, line in enumerate(lines, start=1):
        try:
            row = json.loads(line) if line.strip() else {}
        except json.JSONDecodeError as e:
            raise ZooError(f"{path}: line {number} is not JSON ({e})") from None
        if isinstance(row, dict) and row.get("variant") == variant:
            missing = [k for k in ("train_seconds", "eval_card", "summary") if k not in row]
            missing += [k for k in SUMMARY_KEYS if k not in row.get("summary", {})]
            if missing:
                raise ZooError(f"{path}: row {variant!r} lacks {missing}")
            return row
    raise ZooError(f"{path} has no row {variant!r}")


def add(args: argparse.Namespace) -> None:
    """Check the entry's object, commit, card and checkpoint and the zoo's files, then write the slim file."""
    from tacbpm_tasks import list_objects

    if args.object not in list_objects():
        raise ZooError(f"--object {args.object!r} is not in the catalog (tacbpm_tasks.list_objects())")
    for option, problem in (("--commit", commit_problem(args.commit, REPO)), ("--card", card_problem(args.card))):
        if problem:
            raise ZooError(f"{option}: {problem}")
    manifest = read_manifest()
    if args.name in manifest and not args.replace:
        old = manifest[args.name]
        raise ZooError(
            f"zoo entry {args.name!r} exists ({old.get('card')}, commit {old.get('commit')}, "
            f"{(old.get('eval') or {}).get('success', 'no')} success): pass --replace to replace it, or another name"
        )
    verify_files(manifest, skip={args.name})
    payload = load_checkpoint(args.checkpoint)
    row = ab_row(args.ab_row) if args.ab_row else None
    trained_on = payload.get("card") or (row or {}).get("card")  # the run's own record of its card
    if trained_on is None:
        raise ZooError(
            f"{args.checkpoint} does not record the card it trained on (a checkpoint from before tacbpm kept it): "
            "give --ab-row, the row of the run that trained it"
        )
    if trained_on != args.card:
        raise ZooError(f"--card {args.card!r}: {args.checkpoint} was trained on {trained_on!r}")
    slimmed = slim(payload, source=args.checkpoint)
    out = ZOO / f"{args.name}.pt"
    config = payload.get("config", {})
    first = Path(args.checkpoint).parent / "config.yaml"  # the run's first segment: how it was started
    command = load_yaml(first).get("command") if first.is_file() else config.get("command")
    entry = {
        "file": out.relative_to(ZOO).as_posix(),
        "task": config.get("task"),
        "object": args.object,
        "kind": "teacher" if not config.get("variant") else config["variant"],
        "train_command": command,
        "commit": args.commit,
        "card": args.card,
        "env_steps": int(payload.get("env_steps", 0)),
    }
    if row is not None:
        entry["train_minutes"] = round(row["train_seconds"] / 60, 1)
        command = f"tools/ab_teacher.py (cfg/ab/teachers.yaml variant {row['variant']}), seed 0"
        entry["eval"] = eval_entry(row["summary"], on=row["eval_card"], command=command)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(slimmed, out)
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


def update_manifest(entries: dict[str, dict], zoo: Path | None = None) -> Path:
    """Add (or replace) ``entries`` in ``<zoo>/manifest.yaml``, each with its file's SHA-256; returns its path."""
    zoo = zoo or ZOO
    text = manifest_with(entries, zoo)
    return atomic_write(zoo / "manifest.yaml", text)


def teachers(args: argparse.Namespace) -> None:
    from tacbpm.checkpoints import split_checkpoint
    from tacbpm.files import atomic_save_set
    from tacbpm.runners.teachers import check_one_iteration

    source = Path(args.checkpoint)
    if source.is_dir():  # a folder of teacher_<object>.pt files (a run's, full size)
        files = sorted(source.glob("teacher_*.pt"))
        if not files:
            raise ZooError(f"{source}: no teacher_<object>.pt files")
        payloads = {f: load_checkpoint(f) for f in files}
        try:
            check_one_iteration(payloads, source)
        except ValueError as e:
            raise ZooError(str(e)) from None
        split = {f.stem.removeprefix("teacher_"): payload for f, payload in payloads.items()}
        payload = next(iter(split.values()))
    else:
        payload = load_checkpoint(source)
        try:
            split = split_checkpoint(payload, optimizer=False)
        except ValueError as e:
            raise ZooError(f"{args.checkpoint}: {e}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    slimmed = {name: slim(teacher, source=f"{source} (teacher {name})") for name, teacher in split.items()}
    atomic_save_set({out / f"teacher_{name}.pt": teacher for name, teacher in slimmed.items()})
    print(f"wrote {len(split)} teachers of iteration {payload.get('iter')} to {out}")


def compare(args: argparse.Namespace) -> None:
    """The checkpoint and its packed zoo file: protocol summaries from one seed, and their actions' gap."""
    import tempfile

    import torch

    import tacbpm_tasks
    from tacbpm.eval.policy import load_policy
    from tacbpm.eval.protocol import evaluate
    from tacbpm.runners.checkpoint import env_signature

    payload = load_checkpoint(args.checkpoint)
    task = payload.get("config", {}).get("task", "InHandAnyPose")
    with tempfile.TemporaryDirectory() as tmp:
        packed = Path(tmp) / "zoo_file.pt"
        atomic_save(slim(payload, source=args.checkpoint), packed)
        policies = {}
        for label, path in (("checkpoint", args.checkpoint), ("zoo file", packed)):  # the zoo file: made here
            torch.manual_seed(args.seed)
            cfg = tacbpm_tasks.load_env_cfg(task, objects=(args.object,), num_envs=args.num_envs, device=args.device)
            env = tacbpm_tasks.make_from_cfg(tacbpm_tasks.evaluation_setting(cfg))
            policies[label], _ = load_policy(path, env.get_observations(), env_signature(env), args.device)
            s = evaluate(env, policies[label], args.episodes).summary()
            print(f"{label:10s} success {100 * s['success']:.1f} ± {100 * s['success_ci']:.1f} % of {s['attempts']}, "
                  f"steps {s['steps']:.1f}, drop {100 * s['drop']:.1f} %")  # fmt: skip
        obs, gaps = env.get_observations(), []
        with torch.inference_mode():  # as the protocol steps the env
            for _ in range(args.gap_steps):
                action = policies["checkpoint"](obs)
                gaps.append((policies["zoo file"](obs) - action).abs())
                obs = env.step(action)[0]
    gap = torch.stack(gaps)
    print(f"action gap over {args.gap_steps} steps x {args.num_envs} worlds: max {gap.max():.2e}, "
          f"mean {gap.mean():.2e} (joint targets in [-1, 1])")  # fmt: skip


def evaluate_zoo(args: argparse.Namespace) -> int:
    from tacbpm.cli import eval as eval_cli

    manifest = read_manifest()
    verify_files(manifest)
    in_hand = {n: e for n, e in sorted(manifest.items()) if e.get("task") == "InHandAnyPose"}
    if not in_hand:
        raise ZooError(f"{ZOO / 'manifest.yaml'} holds no InHandAnyPose policy")
    unnamed = [n for n, e in in_hand.items() if not isinstance(e.get("object"), str)]
    if unnamed:
        raise ZooError(f"{ZOO / 'manifest.yaml'}: entries {unnamed} name no object")
    runs = ",".join(f"{n}={e['object']}:{os.path.relpath(ZOO / e['file'])}" for n, e in in_hand.items())
    objects = ",".join(dict.fromkeys(e["object"] for e in in_hand.values()))
    argv = [
        "--table",
        "transfer",
        "--runs",
        runs,
        "--objects",
        objects,
        "--episodes",
        str(args.episodes),
        "--num-envs",
        str(args.num_envs),
        "--device",
        args.device,
        "--out",
        args.out,
        "--name",
        "zoo",
        "--overwrite",
    ]  # fmt: skip  (the zoo's table, made again from the same files and seed at each call)
    return eval_cli.main(argv)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("add", help="add a PPO checkpoint to zoo/")
    p.add_argument("name")
    p.add_argument("checkpoint")
    p.add_argument("--object", required=True, help="the object it was trained and evaluated on")
    p.add_argument("--commit", required=True, help="the commit that trained it")
    p.add_argument("--card", required=True, help="the GPU that trained it")
    p.add_argument("--ab-row", default=None, help="rows.jsonl:variant with its training time and evaluation")
    p.add_argument("--replace", action="store_true", help="replace an entry of the same name (refused otherwise)")
    p = sub.add_parser("teachers", help="an eight-teacher run checkpoint as slim teacher_<object>.pt files")
    p.add_argument("checkpoint", help="model_<it>.pt of an eight-teacher run, or a folder of teacher_<object>.pt")
    p.add_argument("out", help="folder for the teacher_<object>.pt files")
    p = sub.add_parser("slim", help="a PPO checkpoint (actor only, packed layers) or a prior bundle as its zoo file")
    p.add_argument("checkpoint")
    p.add_argument("out")
    p.add_argument("--base", default=None, help="the prior bundle a downstream policy was trained on, where it will "
                   "sit relative to OUT: what the policy shares with it is not stored")  # fmt: skip
    p = sub.add_parser("compare", help="a checkpoint against its packed zoo file: protocol and action gap")
    p.add_argument("checkpoint")
    p.add_argument("--object", required=True)
    p.add_argument("--episodes", type=int, default=512)
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--gap-steps", type=int, default=50, help="steps over which the actions are compared")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p = sub.add_parser("eval", help="evaluate every in-hand policy of the zoo on its object (one table)")
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="runs/zoo")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "eval":
            return evaluate_zoo(args)
        if args.cmd == "slim":
            out = Path(args.out)
            atomic_save(slim(load_checkpoint(args.checkpoint), source=args.checkpoint, out=out, base=args.base), out)
            print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")
            return 0
        {"add": add, "teachers": teachers, "compare": compare}[args.cmd](args)
    except ZooError as e:
        print(f"zoo.py: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a file that cannot be written (disk full) or read
        print(f"zoo.py: error: {describe_os_error(e)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
