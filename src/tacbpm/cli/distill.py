"""``tacbpm-distill``: online multi-teacher distillation of sphere specialists into a prior bundle.

    tacbpm-distill --task InHandAnyPose --teachers runs/InHandAnyPose/<teachers-run>     # the eight specialists
    tacbpm-distill --teachers runs/.../<run> --no-tactile                               # the no-tactile prior
    tacbpm-distill --teachers runs/.../<run> --only sphere_1.0                          # a single-scale prior
    tacbpm-distill --teachers runs/.../<run> --model.tactile taxels                     # also read the taxel grids
    tacbpm-distill --resume runs/InHandAnyPose/<distill-run>
    tacbpm-distill --preset distill_paper --teachers ...                                # the paper's settings
    torchrun --nproc-per-node 2 -m tacbpm.cli.distill --teachers ... --distributed      # one simulation per GPU

``--teachers`` takes run folders (an eight-teacher run contributes its ``teacher_<object>.pt``) or
checkpoint files, comma-separated. The environment is the teachers' own (same physics, reward and
goal curriculum state), with one world partition per teacher in the strided layout. The run folder
gets ``prior.pt`` (normalizer + encoder + prior + decoder + config and name lists) at every save.
``--model.tactile taxels`` distils a controller that also reads the fingertip taxel grids (through a small
CNN per pad, :class:`tacbpm.models.latent_controller.TaxelEncoder`); it turns on the environment's grids
(``env.tactile.taxels``, the default 10 × 7 grid) when the teachers' environment has none.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import tyro

from tacbpm import config_io, runs, zoo
from tacbpm.algorithms.batched_ppo import check_partitions
from tacbpm.algorithms.distillation import DistillCfg
from tacbpm.checkpoints import read_checkpoint
from tacbpm.cli import _run
from tacbpm.cli._run import RunArgs, run_cli
from tacbpm_tasks import EnvCfg, TaxelCfg


@dataclass(kw_only=True)
class ModelArgs:
    """Shortcuts for the student's architecture (the full set is --distill.latent.*)."""

    tactile: Literal["pads", "taxels"] | None = None
    """What of touch the latent controller reads (sets --distill.latent.tactile): 'pads', the five magnitudes
    and contact points; 'taxels', those and the taxel grids (turns on env.tactile.taxels if unset)."""


@dataclass(kw_only=True)
class DistillArgs(RunArgs):
    """Distill PPO teachers into a latent controller (prior bundle)."""

    teachers: str | None = None
    """Teacher run folders or checkpoint files, comma-separated."""
    only: str | None = None
    """Distill only these teacher objects (comma list), e.g. sphere_1.0 for the single-scale prior."""
    no_tactile: bool = False
    """Shortcut for --distill.no-tactile (tactile channels zeroed before normalization)."""
    model: ModelArgs = field(default_factory=ModelArgs)
    env: EnvCfg = field(default_factory=lambda: EnvCfg(task="InHandAnyPose"))
    distill: DistillCfg = field(default_factory=DistillCfg)


def _teacher_env_default(teachers: list[tuple[str, Path]]) -> tuple[EnvCfg, dict]:
    """The teachers' environment config (objects = teacher objects, in order) and curriculum state."""
    payload = read_checkpoint(teachers[0][1])
    env_cfg = config_io.env_cfg_from_dict(payload["config"]["env"], what=f"{teachers[0][1]} env config")
    env_cfg.scene.objects = tuple(name for name, _ in teachers)
    return env_cfg, payload.get("env_state", {})


def _select(teachers: list[tuple[str, Path]], only: str | None) -> list[tuple[str, Path]]:
    if not only:
        return teachers
    wanted = [o.strip() for o in only.split(",") if o.strip()]
    known = {n for n, _ in teachers}
    missing = [o for o in wanted if o not in known]
    if missing:
        raise ValueError(f"--only: no teacher for {missing}; the teachers are {sorted(known)}")
    return [t for t in teachers if t[0] in wanted]


def _check_task(task: str | None, teachers_task: str | None = None) -> None:
    """``--task`` must name a registered task, and the teachers' own once they are read (their env is the run's).

    Raises:
        ValueError: For an unknown task (the line lists the registered ones) or another task than the teachers'.
    """
    import tacbpm_tasks

    known = tacbpm_tasks.list_tasks()
    if task is not None and task not in known:
        raise ValueError(f"--task {task}: unknown task; tacbpm-distill distils teachers of {', '.join(known)}")
    if task is not None and teachers_task is not None and task != teachers_task:
        raise ValueError(
            f"--task {task}: the teachers are {teachers_task} policies and the distillation runs in their "
            f"environment; pass --task {teachers_task} or leave --task out"
        )


def _check_budget(distill: DistillCfg) -> None:
    """Numbers :meth:`DistillCfg.validate` lets through: NaN or infinite values, no checkpoints, a negative time.

    Raises:
        ValueError: Naming the field (``distill.save_interval``), before any environment is built.
    """
    from tacbpm_tasks import check_finite

    check_finite(distill, "distill", what="distillation")
    checks = [
        (distill.save_interval >= 1, "distill.save_interval", "must be >= 1"),
        (distill.max_wall_time >= 0, "distill.max_wall_time", "must be >= 0 (0: no limit)"),
        (distill.max_env_steps >= 0, "distill.max_env_steps", "must be >= 0 (0: no budget)"),
    ]
    for ok, key, why in checks:
        if not ok:
            raise ValueError(f"invalid distillation config: {key} {why}")


def _defaults(argv: list[str]) -> tuple[DistillArgs, dict]:
    from tacbpm.runners.teachers import find_teacher_checkpoints

    pre = argparse.ArgumentParser(add_help=False)
    for flag in ("--teachers", "--only", "--resume", "--preset", "--task"):
        pre.add_argument(flag)
    pre.add_argument("--model.tactile", dest="model_tactile")
    pre.add_argument("--no-tactile", action="store_const", const=True, default=None)
    known, _ = pre.parse_known_args(argv)
    _check_task(known.task)
    if known.resume:
        run_dir, saved = runs.saved_run(known.resume)
        _run.refuse_resume_changes(
            run_dir,
            {
                "--preset": known.preset,
                "--teachers": known.teachers,
                "--only": known.only,
                "--task": known.task,
                "--no-tactile": known.no_tactile,
                "--model.tactile": known.model_tactile,
            },
            {
                "--teachers": saved["teachers"],
                "--only": None,
                "--task": saved["task"],
                "--no-tactile": True if saved["distill"].get("no_tactile") else None,
                "--model.tactile": saved["distill"].get("latent", {}).get("tactile", "pads"),
            },
        )
        args = DistillArgs(
            task=saved["task"],
            teachers=saved["teachers"],
            seed=saved.get("seed"),
            name=saved.get("name", ""),
            env=config_io.env_cfg_from_dict(saved["env"], what=f"{run_dir}/config.yaml env"),
            distill=config_io.from_plain(DistillCfg, saved["distill"], what=f"{run_dir}/config.yaml distill"),
        )
        return args, {}
    if not known.teachers:
        if {"-h", "--help"} & set(argv):  # help without teachers: the env defaults of the task they would have
            import tacbpm_tasks

            env_cfg = tacbpm_tasks.load_env_cfg(known.task or "InHandAnyPose")
            return DistillArgs(task=env_cfg.task, env=env_cfg), {}
        raise ValueError("--teachers is required (run folders or checkpoint files of the PPO teachers)")
    teachers = _select(find_teacher_checkpoints(zoo.resolve_list(known.teachers)), known.only)
    env_cfg, env_state = _teacher_env_default(teachers)
    _check_task(known.task, env_cfg.task)
    preset = config_io.load_preset(known.preset, {"task", "env", "distill"})
    _check_task(preset.get("task"), env_cfg.task)
    env_cfg = config_io.apply_overrides(env_cfg, preset.get("env", {}), what=f"preset {known.preset} env")
    distill = config_io.apply_overrides(DistillCfg(), preset.get("distill", {}), what=f"preset {known.preset} distill")
    teacher_spec = ",".join(str(p.resolve()) for _, p in teachers)  # recorded absolute: resumable from anywhere
    return DistillArgs(task=env_cfg.task, teachers=teacher_spec, env=env_cfg, distill=distill), env_state


def parse_args(argv: list[str] | None = None) -> tuple[DistillArgs, dict]:
    """Parse the command line; returns the resolved arguments and the teachers' environment state.

    Raises:
        ValueError: Invalid values (the message names the field).
    """
    argv = sys.argv[1:] if argv is None else argv
    default, env_state = _defaults(argv)
    args = tyro.cli(DistillArgs, prog="tacbpm-distill", default=default, args=argv, description=__doc__)
    if not args.resume:
        args.teachers = default.teachers  # zoo names resolved, and narrowed to --only
    args.apply_shortcuts(args.env, args.distill)
    if args.no_tactile:
        args.distill.no_tactile = True
    if args.model.tactile is not None:
        args.distill.latent.tactile = args.model.tactile
    if args.distill.latent.tactile == "taxels" and args.env.tactile.taxels is None:
        args.env.tactile.taxels = TaxelCfg()
    args.env.validate()
    k = len(dict.fromkeys(args.env.scene.objects))
    _run.apply_auto_num_envs(
        args, args.env, num_steps=args.distill.num_steps_per_env, step=k, valid=args.distill.validate
    )
    check_partitions(args.env.scene.num_envs, k)
    _check_budget(args.distill)
    args.distill.validate(args.env.scene.num_envs)
    return args, env_state


def prepare(args: DistillArgs, env_state: dict, *, command: str | None = None) -> Callable[[], Path]:
    """Build and check everything (teachers, student, a resumed checkpoint) before writing; returns ``start``.

    Args:
        args: The parsed arguments.
        env_state: The teachers' environment state (their curriculum).
        command: The command line to record (default: this process's).

    Raises:
        ValueError, KeyError, OSError: Bad input (named in the message); nothing is written then.
    """
    import tacbpm_tasks
    from tacbpm.runners.checkpoint import env_signature
    from tacbpm.runners.distillation_runner import DistillationRunner
    from tacbpm.runners.teachers import FrozenActor, find_teacher_checkpoints

    config = args.run_config(command, teachers=args.teachers, env=args.env, distill=args.distill)

    def build(run_dir: Path | None, _checkpoint: Path | None) -> DistillationRunner:
        env = tacbpm_tasks.make_from_cfg(args.env)
        if env_state:
            env.load_state_dict(env_state)  # the teachers' goal curriculum
        teachers = find_teacher_checkpoints(args.teachers)
        obs, signature = env.get_observations(), env_signature(env)
        actors = [FrozenActor(path, obs, signature, env.device) for _, path in teachers]
        return DistillationRunner(
            env,
            args.distill,
            actors,
            [n for n, _ in teachers],
            log_dir=str(run_dir) if run_dir else None,
            device=env.device,
            run_config=config_io.to_plain(config),
            progress=args.progress,
        )

    name = "distill_no_tactile" if args.distill.no_tactile else "distill"
    start = args.start(name=name, config=config, build=build, budget=args.distill)

    def distill() -> Path | None:
        run_dir = start()
        if run_dir is not None:
            print(f"prior bundle: {run_dir / 'prior.pt'}")
        return run_dir

    return distill


def run(args: DistillArgs, env_state: dict) -> Path:
    """Distill; returns the run folder."""
    return prepare(args, env_state)()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-distill``: one line and exit 2 for bad input, also after parsing."""
    command = None if argv is None else _run.command_line("tacbpm-distill", argv)
    return run_cli("tacbpm-distill", lambda: prepare(*parse_args(argv), command=command))


if __name__ == "__main__":
    sys.exit(main())
