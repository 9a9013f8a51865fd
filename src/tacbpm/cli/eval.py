"""``tacbpm-eval``: the evaluation protocol and the paper's tables.

    tacbpm-eval --checkpoint runs/.../model_999.pt --objects sphere_0.3,sphere_1.2,block_01 --episodes 1000
    tacbpm-eval --checkpoint runs/.../prior.pt --bundle-mode prior --objects spheres          # a prior bundle
    tacbpm-eval --table sphere-generalist --runs scratch=A.pt,no-tactile=B.pt,ours=C.pt       # Table II layout
    tacbpm-eval --table transfer --runs scratch=A.pt,frozen-decoder=B.pt,main=C.pt --objects block_03,multi
    tacbpm-eval --table axis --runs scratch=A.pt,no-tactile=B.pt,ours=C.pt --objects block_03,bottle_02   # Table IV
    tacbpm-eval --table grasp --runs scratch=A.pt,ours=B.pt --episodes 1024                     # Table V (arm-hand)

Each row is ``--episodes`` attempts from a fixed seed (row k uses seed ``--seed + k``), deterministic
policy, goals uniform on SO(3), success within 0.2 rad. Writes ``<out>/<name>.md`` and ``.csv``.
For ``--table transfer`` and ``--table grasp`` the runs may be per-object checkpoints:
``main=block_03:A.pt|multi:B.pt``. Grasp-to-AnyPose rows (the task is read from the checkpoint) are one
goal per episode: success (%), position error (cm) and rotation error (deg), failures counted as 20 cm / 20°.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from tacbpm.cli._run import USER_ERRORS, env_cfg_from_dict, error_line

SEEN_SPHERES = tuple(f"sphere_{s / 10:.1f}" for s in range(3, 11))
UNSEEN = ("sphere_1.1", "sphere_1.2", "block_01", "trash_can_01", "switch_01", "box_01", "bottle_03", "strawberry")
TRANSFER_OBJECTS = ("block_03", "block_05", "bottle_01", "fruit_02", "trash_can_02", "multi")
GRASP_OBJECTS = ("small_hammer", "blue_brush", "staples_marker", "mallet_hammer")


@dataclass(kw_only=True)
class EvalArgs:
    """Evaluate policies with the paper's protocol."""

    checkpoint: str | None = None
    """Policy checkpoint (model_<it>.pt, teacher_<object>.pt) or prior bundle (prior.pt)."""
    objects: str | None = None
    """Comma list of rows; 'spheres' = the eight teacher scales, 'multi' = the Multi set pooled."""
    table: Literal["sphere-generalist", "transfer", "axis", "grasp"] | None = None
    """Write one of the paper's layouts from several --runs."""
    task: str | None = None
    """Refuse checkpoints of any other task (--table implies its task)."""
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
    from tacbpm_tasks import evaluation_setting

    config = checkpoint_config(path)
    if "env" not in config:
        raise ValueError(f"{path} stores no environment config; evaluate a checkpoint written by tacbpm")
    env = env_cfg_from_dict(config["env"], what=f"{path} env config")
    env.scene.objects = objects
    env.scene.num_envs = args.num_envs
    env.scene.device = args.device
    return evaluation_setting(env)  # SO(3) goals at the final tolerance, one goal per episode


def evaluate_row(path: str, obj: str, args: EvalArgs, seed: int, command: int = -1) -> dict:
    """Protocol summary of one checkpoint on one row (an object, or 'multi' pooled; axis: one command)."""
    import tacbpm_tasks
    from tacbpm.eval.policy import load_policy
    from tacbpm.eval.protocol import evaluate, evaluate_axis, evaluate_grasp
    from tacbpm.runners.checkpoint import env_signature
    from tacbpm_tasks import resolve_objects

    cfg = _env_cfg(path, resolve_objects(obj), args)
    cfg.scene.seed = seed
    cfg.command.fixed_command = command
    env = tacbpm_tasks.make_from_cfg(cfg)
    policy, _ = load_policy(path, env.get_observations(), env_signature(env), env.device, bundle_mode=args.bundle_mode)
    if cfg.task == "AxisRotation":
        return evaluate_axis(env, policy, args.episodes)
    if cfg.task == "GraspAnyPose":
        return evaluate_grasp(env, policy, args.episodes)
    return evaluate(env, policy, args.episodes).summary()


def evaluate_axis_object(path: str, obj: str, args: EvalArgs, seed: int) -> dict[str, dict]:
    """The six command rows of one object (row seeds seed, seed + 1, ...)."""
    from tacbpm_tasks import AXIS_COMMANDS

    return {c: evaluate_row(path, obj, args, seed + k, command=k) for k, c in enumerate(AXIS_COMMANDS)}


TABLE_TASKS = {
    "sphere-generalist": "InHandAnyPose",
    "transfer": "InHandAnyPose",
    "axis": "AxisRotation",
    "grasp": "GraspAnyPose",
}
"""The task each table layout evaluates."""


def check_tasks(paths: list[str], expected: str | None, *, why: str) -> str:
    """The one task of ``paths``' checkpoints, checked before any episode runs.

    Raises:
        ValueError: If a checkpoint is of another task than ``expected``, or the checkpoints mix tasks.
    """
    from tacbpm.eval.policy import checkpoint_config

    tasks = {p: checkpoint_config(p).get("task") for p in paths}
    for path, task in tasks.items():
        if expected is not None and task != expected:
            raise ValueError(f"{why} evaluates {expected} policies; {path} is a {task} checkpoint")
    if len(set(tasks.values())) > 1:
        raise ValueError(
            f"the runs mix tasks ({', '.join(f'{p}: {t}' for p, t in tasks.items())}); one table, one task"
        )
    return next(iter(tasks.values()))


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


def _rows(spec: str | None, default: tuple[str, ...]) -> list[str]:
    rows = [o for o in (spec or ",".join(default)).split(",") if o]
    return list(SEEN_SPHERES) if rows == ["spheres"] else rows


def _tables(args: EvalArgs) -> tuple[str, str, str, str]:
    """(markdown, csv, file stem, title) for the requested evaluation."""
    from tacbpm.eval.tables import axis_table, generalist_table, grasp_table, object_table, transfer_table
    from tacbpm_tasks import AXIS_COMMANDS

    commands = list(AXIS_COMMANDS)
    if args.table is None:
        if not args.checkpoint or not args.objects:
            raise ValueError("give --checkpoint and --objects (or --table with --runs)")
        rows = _rows(args.objects, ())
        name = args.name or f"{Path(args.checkpoint).parent.name}_{Path(args.checkpoint).stem}"
        title = f"{args.checkpoint} ({args.episodes} attempts per row)"
        task = check_tasks([args.checkpoint], args.task, why="--task")
        if task == "AxisRotation":
            per_obj = {
                o: evaluate_axis_object(args.checkpoint, o, args, args.seed + 10 * k) for k, o in enumerate(rows)
            }
            return (*axis_table({"policy": per_obj}, commands), name, title)
        if task == "GraspAnyPose":
            per_obj = {o: evaluate_row(args.checkpoint, o, args, args.seed + k) for k, o in enumerate(rows)}
            return (*grasp_table({"policy": per_obj}, rows), name, title)
        summaries = {}
        for k, obj in enumerate(rows):
            summaries[obj] = evaluate_row(args.checkpoint, obj, args, args.seed + k)
            print(f"{obj}: success {100 * summaries[obj]['success']:.2f}% over {args.episodes} attempts")
        return (*object_table(summaries), name, title)
    if not args.runs:
        raise ValueError("--table needs --runs name=checkpoint,...")
    runs = _parse_runs(args.runs)
    paths = [p for t in runs.values() for p in (t.values() if isinstance(t, dict) else [t])]
    check_tasks(paths, args.task or TABLE_TASKS[args.table], why=f"--table {args.table}")
    name = args.name or args.table
    if args.table == "axis":
        objects = _rows(args.objects, ("block_03",))
        results = {
            m: {o: evaluate_axis_object(t, o, args, args.seed + 10 * k) for k, o in enumerate(objects)}
            for m, t in runs.items()
        }
        title = f"axis-conditioned rotation: signed angle [deg] ({args.episodes} attempts per command)"
        return (*axis_table(results, commands), name, title)
    if args.table == "sphere-generalist":
        rows = _rows(args.objects, SEEN_SPHERES + UNSEEN)
        seen, unseen = [o for o in rows if o in SEEN_SPHERES], [o for o in rows if o not in SEEN_SPHERES]
        objects = seen + unseen
    elif args.table == "grasp":
        objects = _rows(args.objects, GRASP_OBJECTS)
    else:
        objects = _rows(args.objects, TRANSFER_OBJECTS)
    results: dict[str, dict] = {}
    for method, target in runs.items():
        results[method] = {}
        for k, obj in enumerate(objects):
            path = target.get(obj) if isinstance(target, dict) else target
            if path is not None:
                results[method][obj] = evaluate_row(path, obj, args, args.seed + k)
                print(f"{method} / {obj}: success {100 * results[method][obj]['success']:.2f}%")
    title = f"{args.table} ({args.episodes} attempts per row)"
    if args.table == "grasp":
        return (*grasp_table(results, objects), name, title)
    if args.table == "sphere-generalist":
        return (*generalist_table(results, seen, unseen), name, title)
    return (*transfer_table(results, objects), name, title)


def check_inputs(args: EvalArgs) -> None:
    """Check everything the evaluation needs before its first episode.

    Sizes, every object name and that ``--out`` can be written; the checkpoints (there, readable, of one task)
    are read by :func:`check_tasks`, also before the first episode.

    Raises:
        ValueError, OSError: Naming the first problem found.
    """
    import tacbpm_tasks
    from tacbpm.cli._run import check_writable_dir

    if args.episodes < 1 or args.num_envs < 1:
        raise ValueError("--episodes and --num-envs must be >= 1")
    for row in _rows(args.objects, ()):
        for name in tacbpm_tasks.resolve_objects(row):
            tacbpm_tasks.get_object(name)  # an unknown name lists the catalog
    check_writable_dir(args.out, "--out")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-eval``."""
    from tacbpm.eval.tables import write_table

    argv = sys.argv[1:] if argv is None else argv
    args = tyro.cli(EvalArgs, args=argv, description=__doc__)
    try:
        check_inputs(args)
        md, csv_text, name, title = _tables(args)
        command = " ".join(["tacbpm-eval", *argv])
        md_path, csv_path = write_table(args.out, name, md, csv_text, title=title, note=f"Command: `{command}`")
    except USER_ERRORS as err:
        print(f"tacbpm-eval: error: {error_line(err)}", file=sys.stderr)
        return 2
    print(f"wrote {md_path} and {csv_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
