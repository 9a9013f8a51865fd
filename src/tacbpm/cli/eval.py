"""``tacbpm-eval``: the evaluation protocol and the paper's tables.

    tacbpm-eval --checkpoint runs/.../model_999.pt --objects sphere_0.3,sphere_1.2,block_01 --episodes 1000
    tacbpm-eval --checkpoint runs/.../prior.pt --bundle-mode prior --objects spheres          # a prior bundle
    tacbpm-eval --table sphere-generalist --runs scratch=A.pt,no-tactile=B.pt,ours=C.pt       # Table II layout
    tacbpm-eval --table transfer --runs scratch=A.pt,frozen-decoder=B.pt,main=C.pt --objects block_03,multi
    tacbpm-eval --table axis --runs scratch=A.pt,no-tactile=B.pt,ours=C.pt --objects block_03,bottle_02   # Table IV
    tacbpm-eval --table grasp --runs scratch=A.pt,ours=B.pt --episodes 1024                     # Table V (arm-hand)
    tacbpm-eval --robustness --checkpoint zoo:teacher_sphere_0.5 --objects sphere_0.5          # what breaks it

Each row is ``--episodes`` attempts from a fixed seed (row k uses seed ``--seed + k``), deterministic
policy, goals uniform on SO(3), success within 0.2 rad. Writes ``<out>/<name>.md`` and ``.csv``; stopped by
SIGINT/SIGTERM/SIGHUP, it writes the rows finished so far there, marked partial, and exits 130/143/129.
For ``--table transfer`` and ``--table grasp`` the runs may be per-object checkpoints:
``main=block_03:A.pt|multi:B.pt``. Grasp-to-AnyPose rows (the task is read from the checkpoint) are one
goal per episode: success (%), position error (cm) and rotation error (deg), failures counted as 20 cm / 20°.
``--robustness`` evaluates one in-hand policy on one object under each single perturbation of
:data:`tacbpm.eval.robustness.PERTURBATIONS` (``--perturbations`` picks some) at its levels, every cell from
``--seed``; it writes ``<name>.md``, ``.csv`` and a plot ``<name>.png`` of success against level.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Literal

import tyro

from tacbpm import zoo
from tacbpm.cli._run import USER_ERRORS, error_line
from tacbpm.config_io import env_cfg_from_dict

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
    protocol: Literal["attempts", "consecutive"] = "attempts"
    """'attempts': the paper's (one goal per episode, success within 0.2 rad, the rate per attempt);
    'consecutive': goals in a row within 0.1 rad, cap 50, as OpenAI and DexPBT count them, with the share of
    episodes that reached a goal (Isaac Lab's rate); --episodes is then the number of episodes. In-hand only."""
    bundle_mode: Literal["encoder", "prior"] = "encoder"
    """Prior bundles: decode the goal-conditioned posterior mean, or the goal-free prior mean."""
    out: str = "results"
    """Output folder."""
    name: str | None = None
    """Output file stem (default: derived from the checkpoint or the table)."""
    overwrite: bool = False
    """Replace a complete table of the same name in --out (refused otherwise, before any episode runs)."""
    robustness: bool = False
    """Evaluate --checkpoint on one --objects row under each single perturbation at its levels (a table and a
    plot of success against level; every cell from --seed)."""
    perturbations: str | None = None
    """With --robustness: a comma list of the perturbations to evaluate (default: all of them)."""


def _env_cfg(path: str, objects: tuple[str, ...], args: EvalArgs) -> object:
    """The checkpoint's environment config on ``objects``, sized by ``args``, in the attempts protocol's setting."""
    from tacbpm.eval.policy import checkpoint_config
    from tacbpm_tasks import evaluation_setting

    config = checkpoint_config(path)
    if "env" not in config:
        raise ValueError(f"{path} stores no environment config; evaluate a checkpoint written by tacbpm")
    env_cfg = env_cfg_from_dict(config["env"], what=f"{path} env config")
    env_cfg.scene.objects = objects
    env_cfg.scene.num_envs = args.num_envs
    env_cfg.scene.device = args.device
    return evaluation_setting(env_cfg)  # SO(3) goals at the final tolerance, one goal per episode


def evaluate_row(
    path: str, obj: str, args: EvalArgs, seed: int, command: int = -1, adjust: Callable | None = None
) -> dict:
    """Protocol summary of one checkpoint on one row (an object, or 'multi' pooled; axis: one command).

    ``adjust`` changes the env config after the evaluation setting (a robustness cell's perturbation).
    """
    import tacbpm_tasks
    from tacbpm.eval.policy import load_policy
    from tacbpm.eval.protocol import evaluate, evaluate_axis, evaluate_grasp
    from tacbpm.runners.checkpoint import env_signature
    from tacbpm_tasks import resolve_objects

    cfg = _env_cfg(path, resolve_objects(obj), args)
    cfg.scene.seed = seed
    cfg.command.fixed_command = command
    if adjust is not None:
        adjust(cfg)
        cfg.validate()
    timeout = tacbpm_tasks.consecutive_goals_setting(cfg) if args.protocol == "consecutive" else 0
    env = tacbpm_tasks.make_from_cfg(cfg)
    policy, _ = load_policy(path, env.get_observations(), env_signature(env), env.device, bundle_mode=args.bundle_mode)
    if args.protocol == "consecutive":
        from tacbpm.eval.protocol import evaluate_consecutive

        runs = evaluate_consecutive(env, policy, args.episodes, goal_timeout=timeout, cap=tacbpm_tasks.CONSECUTIVE_CAP)
        return runs.summary()
    if cfg.task == "AxisRotation":
        return evaluate_axis(env, policy, args.episodes)
    if cfg.task == "GraspAnyPose":
        return evaluate_grasp(env, policy, args.episodes)
    return evaluate(env, policy, args.episodes).summary()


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
        if target.startswith(zoo.PREFIX):
            runs[name] = zoo.resolve(target)
        elif "|" in target or (":" in target and not Path(target).exists()):
            parts = (part.split(":", 1) for part in target.split("|"))
            runs[name] = {obj: zoo.resolve(path) for obj, path in parts}
        else:
            runs[name] = target
    return runs


def _rows(spec: str | None, default: tuple[str, ...]) -> list[str]:
    rows = [o for o in (spec or ",".join(default)).split(",") if o]
    return list(SEEN_SPHERES) if rows == ["spheres"] else rows


@dataclass(kw_only=True)
class TablePlan:
    """The rows of one evaluation, each evaluated on its own, and how their results make the table."""

    name: str
    """Output file stem."""
    title: str
    """The Markdown table's heading."""
    rows: list[tuple[tuple[str, ...], Callable[[], dict]]]
    """Where each row's summary goes in the nested results (e.g. method, object, command), and what evaluates it."""
    render: Callable[[dict], tuple[str, str]]
    """(Markdown, CSV) of the nested results, whole or with rows missing."""
    results: dict = field(default_factory=dict)
    """The finished rows' summaries, nested as ``rows`` says (and the empty methods a full table shows)."""
    say: Callable[[tuple[str, ...], dict], str] | None = None
    """The line printed when a row is done."""
    finished: int = 0
    """How many of ``rows`` are done (they run in order)."""

    def run(self) -> None:
        """Evaluate the rows not done yet, in order, each stored as soon as it is done."""
        for key, evaluate in self.rows[self.finished :]:
            summary = evaluate()
            node = self.results
            for k in key[:-1]:
                node = node.setdefault(k, {})
            node[key[-1]] = summary
            self.finished += 1
            if self.say is not None:
                print(self.say(key, summary), flush=True)


def _success_line(key: tuple[str, ...], summary: dict, episodes: int | None = None) -> str:
    if episodes is not None:
        return f"{key[-1]}: success {100 * summary['success']:.2f}% over {episodes} attempts"
    return f"{' / '.join(key)}: success {100 * summary['success']:.2f}%"


def _consecutive_line(key: tuple[str, ...], s: dict) -> str:
    return (
        f"{key[-1]}: {s['consecutive']:.2f} consecutive goals (median {s['goals_median']:g}) over {s['episodes']} "
        f"episodes; {100 * s['any_goal']:.1f}% reached one"
    )


def _axis_rows(method: str, path: str, objects: list[str], args: EvalArgs) -> list:
    """Six command rows per object (object k's command c uses seed ``--seed + 10 k + c``)."""
    from tacbpm_tasks import AXIS_COMMANDS

    return [
        ((method, o, c), partial(evaluate_row, path, o, args, args.seed + 10 * k + j, command=j))
        for k, o in enumerate(objects)
        for j, c in enumerate(AXIS_COMMANDS)
    ]


def plan_table(args: EvalArgs) -> TablePlan:
    """The rows and layout of the requested evaluation; every checkpoint is checked first (:func:`check_tasks`)."""
    from tacbpm.eval.tables import (
        axis_table,
        consecutive_table,
        generalist_table,
        grasp_table,
        object_table,
        transfer_table,
    )
    from tacbpm_tasks import AXIS_COMMANDS

    commands = list(AXIS_COMMANDS)
    if args.robustness:
        return _robustness_plan(args)
    if args.table is None:
        if not args.checkpoint or not args.objects:
            raise ValueError("give --checkpoint and --objects (or --table with --runs)")
        ckpt, rows = args.checkpoint, _rows(args.objects, ())
        name = args.name or f"{Path(ckpt).parent.name}_{Path(ckpt).stem}"
        title = f"{ckpt} ({args.episodes} attempts per row)"
        task = check_tasks([ckpt], args.task, why="--task")
        if args.protocol == "consecutive":
            if task != "InHandAnyPose":
                raise ValueError(f"--protocol consecutive counts goals of InHandAnyPose; {ckpt} is a {task} policy")
            title = f"{ckpt}: consecutive goals within 0.1 rad, cap 50 ({args.episodes} episodes per row)"
            plan_rows = [((o,), partial(evaluate_row, ckpt, o, args, args.seed + k)) for k, o in enumerate(rows)]
            return TablePlan(
                name=f"{name}_consecutive" if not args.name else name,
                title=title,
                rows=plan_rows,
                render=consecutive_table,
                say=_consecutive_line,
            )
        if task == "AxisRotation":
            return TablePlan(
                name=name,
                title=title,
                rows=_axis_rows("policy", ckpt, rows, args),
                render=partial(axis_table, commands=commands),
            )
        grasp = task == "GraspAnyPose"
        plan_rows = [
            (("policy", o) if grasp else (o,), partial(evaluate_row, ckpt, o, args, args.seed + k))
            for k, o in enumerate(rows)
        ]
        if grasp:
            return TablePlan(name=name, title=title, rows=plan_rows, render=partial(grasp_table, objects=rows))
        return TablePlan(
            name=name,
            title=title,
            rows=plan_rows,
            render=object_table,
            say=partial(_success_line, episodes=args.episodes),
        )
    if not args.runs:
        raise ValueError("--table needs --runs name=checkpoint,...")
    if args.protocol != "attempts":
        raise ValueError(
            f"--table {args.table} is the paper's layout (the attempts protocol); --protocol "
            f"{args.protocol} writes the per-object table of one --checkpoint"
        )
    runs = _parse_runs(args.runs)
    paths = [p for t in runs.values() for p in (t.values() if isinstance(t, dict) else [t])]
    check_tasks(paths, args.task or TABLE_TASKS[args.table], why=f"--table {args.table}")
    name, title = args.name or args.table, f"{args.table} ({args.episodes} attempts per row)"
    if args.table == "axis":
        objects = _rows(args.objects, ("block_03",))
        title = f"axis-conditioned rotation: signed angle [deg] ({args.episodes} attempts per command)"
        plan_rows = [row for m, t in runs.items() for row in _axis_rows(m, t, objects, args)]
        return TablePlan(
            name=name,
            title=title,
            rows=plan_rows,
            render=partial(axis_table, commands=commands),
            results={m: {} for m in runs},
        )
    if args.table == "sphere-generalist":
        rows = _rows(args.objects, SEEN_SPHERES + UNSEEN)
        seen, unseen = [o for o in rows if o in SEEN_SPHERES], [o for o in rows if o not in SEEN_SPHERES]
        objects = seen + unseen
        render = partial(generalist_table, seen=seen, unseen=unseen)
    else:
        objects = _rows(args.objects, GRASP_OBJECTS if args.table == "grasp" else TRANSFER_OBJECTS)
        render = partial(grasp_table if args.table == "grasp" else transfer_table, objects=objects)
    plan_rows = []
    for method, target in runs.items():
        for k, obj in enumerate(objects):
            path = target.get(obj) if isinstance(target, dict) else target
            if path is not None:
                plan_rows.append(((method, obj), partial(evaluate_row, path, obj, args, args.seed + k)))
    return TablePlan(
        name=name, title=title, rows=plan_rows, render=render, results={m: {} for m in runs}, say=_success_line
    )


def _robustness_plan(args: EvalArgs) -> TablePlan:
    """``--robustness``: the nominal cell and each perturbation's levels, of one in-hand checkpoint on one object."""
    from tacbpm.eval import robustness

    if args.table or not args.checkpoint or not args.objects or len(_rows(args.objects, ())) != 1:
        raise ValueError("--robustness evaluates one --checkpoint on one --objects row (no --table)")
    if args.protocol != "attempts":
        raise ValueError("--robustness uses the attempts protocol")
    (obj,) = _rows(args.objects, ())
    task = check_tasks([args.checkpoint], args.task, why="--task")
    if task != "InHandAnyPose":
        raise ValueError(f"--robustness evaluates InHandAnyPose policies; {args.checkpoint} is a {task} policy")
    from tacbpm.eval.policy import checkpoint_config

    taxels = bool((checkpoint_config(args.checkpoint).get("env", {}).get("tactile") or {}).get("taxels"))
    names = robustness.pick(args.perturbations, taxels=taxels)
    rows = []
    for name, level in robustness.cells(names):
        cell = partial(evaluate_row, args.checkpoint, obj, args, args.seed, adjust=robustness.adjust(name, level))
        rows.append(((name, f"{level:g}"), cell))
    stem = args.name or f"{Path(args.checkpoint).parent.name}_{Path(args.checkpoint).stem}_{obj}_robustness"
    shown = os.path.relpath(args.checkpoint) if Path(args.checkpoint).resolve().is_relative_to(Path.cwd()) else None
    title = f"robustness of {shown or args.checkpoint} on {obj} ({args.episodes} attempts per cell, seed {args.seed})"
    return TablePlan(name=stem, title=title, rows=rows, render=robustness.robustness_table, say=_cell_line)


def _cell_line(key: tuple[str, ...], summary: dict) -> str:
    return f"{key[0]} {key[1]}: success {100 * summary['success']:.1f}%"


def check_inputs(args: EvalArgs) -> None:
    """Check everything the evaluation needs before its first episode.

    Sizes, every object name and that ``--out`` can be written; the checkpoints (there, readable, of one task)
    are read by :func:`check_tasks`, also before the first episode.

    Raises:
        ValueError, OSError: Naming the first problem found.
    """
    import tacbpm_tasks
    from tacbpm.runs import check_writable_dir

    if args.episodes < 1 or args.num_envs < 1:
        raise ValueError("--episodes and --num-envs must be >= 1")
    for row in _rows(args.objects, ()):
        for name in tacbpm_tasks.resolve_objects(row):
            tacbpm_tasks.get_object(name)  # an unknown name lists the catalog
    check_writable_dir(args.out, "--out")


def check_not_overwriting(args: EvalArgs, name: str) -> None:
    """Refuse to replace a complete table in ``--out`` without ``--overwrite`` (a finished evaluation is kept).

    Raises:
        ValueError: If ``<out>/<name>.csv`` is a complete table and ``--overwrite`` is not given.
    """
    from tacbpm.eval.tables import complete_table

    existing = complete_table(args.out, name)
    if existing is not None and not args.overwrite:
        raise ValueError(
            f"{existing} is a complete table already: pass --overwrite to replace it, or --name for another file"
        )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-eval``.

    SIGINT, SIGTERM and SIGHUP stop it at once; the rows finished by then are written as the table (marked partial)
    and it exits with one line naming the files and 128 + the signal (130, 143, 129).
    """
    from tacbpm.eval.tables import write_table
    from tacbpm.runners.stop import RunInterrupted, interrupting_signals

    argv = sys.argv[1:] if argv is None else argv
    args = tyro.cli(EvalArgs, prog="tacbpm-eval", args=argv, description=__doc__)
    note, plan = f"Command: `{' '.join(['tacbpm-eval', *argv])}`", None
    with interrupting_signals():
        try:
            if args.checkpoint:
                args.checkpoint = zoo.resolve(args.checkpoint)
            check_inputs(args)
            plan = plan_table(args)
            check_not_overwriting(args, plan.name)
            plan.run()
            md, csv_text = plan.render(plan.results)
            md_path, csv_path = write_table(args.out, plan.name, md, csv_text, title=plan.title, note=note)
            if args.robustness:
                from tacbpm.eval.robustness import plot

                print(f"plot: {plot(plan.results, Path(args.out) / f'{plan.name}.png', plan.title)}")
        except USER_ERRORS as err:
            print(f"tacbpm-eval: error: {error_line(err)}", file=sys.stderr)
            return 2
        except (RunInterrupted, KeyboardInterrupt) as err:
            signum = err.signum if isinstance(err, RunInterrupted) else signal.SIGINT
            return _write_partial(args, plan, signum, note)
    print(f"wrote {md_path} and {csv_path}")
    return 0


def _write_partial(args: EvalArgs, plan: TablePlan | None, signum: int, note: str) -> int:
    """The table of the rows ``plan`` finished before signal ``signum``, marked partial; returns 128 + signum."""
    from tacbpm.eval.tables import complete_table, mark_partial, write_table
    from tacbpm.runners.stop import RunInterrupted

    stopped = f"stopped by {signal.Signals(signum).name}"
    if plan is None or plan.finished == 0:
        print(f"tacbpm-eval: {stopped} before the first row finished; nothing was written", file=sys.stderr)
        return 128 + signum
    why = f"{stopped} after {plan.finished} of {len(plan.rows)} rows"
    partial = plan.finished < len(plan.rows)  # else it came as the whole table was written: it is whole
    name = plan.name
    if partial and complete_table(args.out, name) is not None:  # a partial table never replaces a complete one
        name = f"{name}.partial"
    try:
        md, csv_text = plan.render(plan.results)
        if partial:
            md, csv_text = f"**Partial**: {why}\n\n{md}", mark_partial(csv_text, why)
        md_path, csv_path = write_table(args.out, name, md, csv_text, title=plan.title, note=note)
    except USER_ERRORS as err:
        print(f"tacbpm-eval: {why}; error: {error_line(err)}", file=sys.stderr)
        return 2
    except (RunInterrupted, KeyboardInterrupt):  # a second signal while writing: the files are whole or old
        print(f"tacbpm-eval: {why}; stopped again while writing {args.out}", file=sys.stderr)
        return 128 + signum
    kept = f"; the complete {plan.name}.md beside them is kept" if name != plan.name else ""
    print(f"tacbpm-eval: {why}; wrote {md_path} and {csv_path}{' (partial)' if partial else ''}{kept}", file=sys.stderr)
    return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
