"""``tacbpm-eval``: the evaluation protocol and the paper's tables.

    tacbpm-eval --checkpoint runs/.../model_999.pt --objects sphere_0.3,sphere_1.2,block_01 --episodes 1000
    tacbpm-eval --checkpoint runs/.../prior.pt --bundle-mode prior --objects spheres          # a prior bundle
    tacbpm-eval --table sphere-generalist --runs scratch=A.pt,no-tactile=B.pt,ours=C.pt       # Table II layout
    tacbpm-eval --table transfer --runs scratch=A.pt,frozen-decoder=B.pt,main=C.pt --objects block_03,multi

Each row is ``--episodes`` attempts from a fixed seed (row k uses seed ``--seed + k``), deterministic
policy, goals uniform on SO(3), success within 0.2 rad. Writes ``<out>/<name>.md`` and ``.csv``.
For ``--table transfer`` the runs may be per-object checkpoints: ``main=block_03:A.pt|multi:B.pt``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from tacbpm.cli._run import from_plain

SEEN_SPHERES = tuple(f"sphere_{s / 10:.1f}" for s in range(3, 11))
UNSEEN = ("sphere_1.1", "sphere_1.2", "block_01", "trash_can_01", "switch_01", "box_01", "bottle_03", "strawberry")
TRANSFER_OBJECTS = ("block_03", "block_05", "bottle_01", "fruit_02", "trash_can_02", "multi")


@dataclass(kw_only=True)
class EvalArgs:
    """Evaluate policies with the paper's protocol."""

    checkpoint: str | None = None
    """Policy checkpoint (model_<it>.pt, teacher_<object>.pt) or prior bundle (prior.pt)."""
    objects: str | None = None
    """Comma list of rows; 'spheres' = the eight teacher scales, 'multi' = the Multi set pooled."""
    table: Literal["sphere-generalist", "transfer"] | None = None
    """Write one of the paper's layouts from several --runs."""
    runs: str | None = None
    """Methods for --table: name=checkpoint,... (transfer: name=object:ckpt|object:ckpt,... also works)."""
    episodes: int = 1000
    """Attempts per row."""
    num_envs: int = 256
    """Parallel worlds (attempts are batched: ceil(episodes / num_envs) episodes per world)."""
    device: str = "cpu"
    """cpu or cuda:N."""
    seed: int = 0
    """Seed of the first row (row k uses seed + k)."""
    bundle_mode: Literal["encoder", "prior"] = "encoder"
    """Prior bundles: decode the goal-conditioned posterior mean, or the goal-free prior mean."""
    out: str = "results"
    """Output folder."""
    name: str | None = None
    """Output file stem (default: derived from the checkpoint or the table)."""


def _env_cfg(path: str, objects: tuple[str, ...], args: EvalArgs) -> object:
    from tacbpm.eval.policy import checkpoint_config
    from tacbpm_tasks.config import EnvCfg

    config = checkpoint_config(path)
    if "env" not in config:
        raise ValueError(f"{path} stores no environment config; evaluate a checkpoint written by tacbpm")
    env = from_plain(EnvCfg, config["env"], what=f"{path} env config")
    env.scene.objects = objects
    env.scene.num_envs = args.num_envs
    env.scene.device = args.device
    env.curriculum.enabled = False  # evaluation: SO(3) goals, final tolerance
    return env


def evaluate_row(path: str, obj: str, args: EvalArgs, seed: int) -> dict:
    """Protocol summary of one checkpoint on one row (an object, or 'multi' pooled)."""
    import tacbpm_tasks
    from tacbpm.eval.policy import load_policy
    from tacbpm.eval.protocol import evaluate
    from tacbpm.runners.checkpoint import env_signature
    from tacbpm_tasks.envs.in_hand_any_pose import resolve_objects

    cfg = _env_cfg(path, resolve_objects(obj), args)
    cfg.scene.seed = seed
    env = tacbpm_tasks.make_from_cfg(cfg)
    policy, _ = load_policy(path, env.get_observations(), env_signature(env), env.device, bundle_mode=args.bundle_mode)
    return evaluate(env, policy, args.episodes).summary()


def _parse_runs(spec: str) -> dict[str, dict[str, str] | str]:
    runs: dict[str, dict[str, str] | str] = {}
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        if "=" not in item:
            raise ValueError(f"--runs entries are name=checkpoint, got '{item}'")
        name, target = item.split("=", 1)
        if "|" in target or (":" in target and not Path(target).exists()):
            runs[name] = dict(part.split(":", 1) for part in target.split("|"))
        else:
            runs[name] = target
    return runs


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-eval``."""
    from tacbpm.eval.tables import generalist_table, object_table, transfer_table, write_table

    args = tyro.cli(EvalArgs, args=sys.argv[1:] if argv is None else argv, description=__doc__)
    try:
        if args.episodes < 1 or args.num_envs < 1:
            raise ValueError("--episodes and --num-envs must be >= 1")
        if args.table is None:
            if not args.checkpoint or not args.objects:
                raise ValueError("give --checkpoint and --objects (or --table with --runs)")
            rows = [o for o in args.objects.split(",") if o]
            rows = list(SEEN_SPHERES) if rows == ["spheres"] else rows
            summaries = {}
            for k, obj in enumerate(rows):
                summaries[obj] = evaluate_row(args.checkpoint, obj, args, args.seed + k)
                print(f"{obj}: success {100 * summaries[obj]['success']:.2f}% over {args.episodes} attempts")
            md, csv_text = object_table(summaries)
            name = args.name or f"{Path(args.checkpoint).parent.name}_{Path(args.checkpoint).stem}"
            title = f"{args.checkpoint} ({args.episodes} attempts per row)"
        else:
            if not args.runs:
                raise ValueError("--table needs --runs name=checkpoint,...")
            runs = _parse_runs(args.runs)
            if args.table == "sphere-generalist":
                seen, unseen = list(SEEN_SPHERES), list(UNSEEN)
                if args.objects:
                    rows = [o for o in args.objects.split(",") if o]
                    seen, unseen = [o for o in rows if o in SEEN_SPHERES], [o for o in rows if o not in SEEN_SPHERES]
                objects = seen + unseen
            else:
                objects = [o for o in (args.objects or ",".join(TRANSFER_OBJECTS)).split(",") if o]
            results = {}
            for method, target in runs.items():
                results[method] = {}
                for k, obj in enumerate(objects):
                    path = target.get(obj) if isinstance(target, dict) else target
                    if path is None:
                        continue
                    results[method][obj] = evaluate_row(path, obj, args, args.seed + k)
                    print(f"{method} / {obj}: success {100 * results[method][obj]['success']:.2f}%")
            if args.table == "sphere-generalist":
                md, csv_text = generalist_table(results, seen, unseen)
            else:
                md, csv_text = transfer_table(results, objects)
            name = args.name or args.table
            title = f"{args.table} ({args.episodes} attempts per row)"
    except (ValueError, KeyError, FileNotFoundError) as err:
        print(f"tacbpm-eval: error: {err}", file=sys.stderr)
        return 2
    command = " ".join(["tacbpm-eval", *(sys.argv[1:] if argv is None else argv)])
    md_path, csv_path = write_table(args.out, name, md, csv_text, title=title, note=f"Command: `{command}`")
    print(f"wrote {md_path} and {csv_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
