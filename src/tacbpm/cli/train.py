"""``tacbpm-train``: PPO teachers (one sphere specialist, or eight in one simulation) and downstream policies.

    tacbpm-train --task InHandAnyPose --object sphere_0.5 --num-envs 8192 --device cuda:0
    tacbpm-train --task InHandAnyPose --teachers spheres --num-envs 8192 --device cuda:0
    tacbpm-train --task InHandAnyPose --object block_03 --prior runs/.../prior.pt          # TacBPM (main)
    tacbpm-train --task InHandAnyPose --object multi --prior runs/.../prior.pt --variant frozen-decoder
    tacbpm-train --task InHandAnyPose --object block_03 --variant scratch                  # PPO without the prior
    tacbpm-train --resume runs/InHandAnyPose/<run>                 # continue where it stopped
    tacbpm-train --preset teacher_sphere --agent.learning-rate 1e-4 --env.scene.num-envs 64

Variants (``--variant``, see ``tacbpm.runners.variants``): main (default with --prior), frozen-decoder,
no-tactile, single-scale, action-residual, pretrained-actor (--pretrained <teacher.pt>), scratch (the teachers'
action head, no prior), scratch-plain (raw absolute targets).

Precedence: task defaults < ``--preset`` (a shipped preset by name, or a YAML) < ``--env.*``/``--agent.*`` flags < the
shortcuts (``--num-envs``, ``--device``, ``--seed``, ``--max-iterations``). ``--resume`` starts from the
run's saved config instead of the task defaults; flags still override it (e.g. a larger budget).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from tacbpm import config_io, runs, zoo
from tacbpm.algorithms.batched_ppo import check_partitions
from tacbpm.cli import _run
from tacbpm.cli._run import RunArgs, run_cli
from tacbpm.config import AgentCfg, Variant, ppo_train_dict
from tacbpm_tasks import EnvCfg


@dataclass(kw_only=True)
class TrainArgs(RunArgs):
    """Train a PPO policy on a registered task."""

    object: str | None = None
    """Object(s): a catalog name, a comma list (strided over worlds), 'multi' or 'spheres'."""
    teachers: str | None = None
    """Eight-specialist mode: one policy per object of this list ('spheres' = scales 0.3 … 1.0), one simulation."""
    robot: str | None = None
    """Your own hand: a YAML of HandSpec fields (tacbpm_tasks.load_hand_spec); default: the task's hand."""
    prior: str | None = None
    """Prior bundle (prior.pt from tacbpm-distill) for the downstream variants."""
    variant: Variant | None = None
    """Downstream method or baseline; default 'main' when --prior is given, else teacher training."""
    pretrained: str | None = None
    """Teacher checkpoint finetuned by --variant pretrained-actor."""
    env: EnvCfg = field(default_factory=lambda: EnvCfg(task="InHandAnyPose"))
    agent: AgentCfg = field(default_factory=AgentCfg)


def _defaults(argv: list[str]) -> tuple[TrainArgs, tuple[Path, dict] | None]:
    """Defaults before the flags: the saved config of a resumed run, or task defaults plus the preset.

    Returns:
        The defaults, and the resumed run's folder and newest config segment (``None`` for a new run).
    """
    import tacbpm_tasks
    from tacbpm_tasks import resolve_objects

    pre = argparse.ArgumentParser(add_help=False)
    for flag in ("--task", "--object", "--teachers", "--resume", "--preset", "--robot", "--variant", "--prior"):
        pre.add_argument(flag)
    pre.add_argument("--pretrained")
    known, _ = pre.parse_known_args(argv)
    for key in ("prior", "pretrained"):  # zoo:<name> -> the zoo's file
        if getattr(known, key):
            setattr(known, key, zoo.resolve(getattr(known, key)))
    if known.resume:
        run_dir, saved = runs.saved_run(known.resume)
        objects = list(saved["env"]["scene"]["objects"])
        _run.refuse_resume_changes(
            run_dir,
            {
                "--preset": known.preset,
                "--task": known.task,
                "--variant": known.variant,
                "--object": list(resolve_objects(known.object)) if known.object else None,
                "--teachers": list(resolve_objects(known.teachers)) if known.teachers else None,
                "--robot": known.robot and str(Path(known.robot).resolve()),
                # a run with a prior (pretrained actor) takes the same file again, moved: resumed_input below
                "--prior": None if saved.get("prior") else known.prior,
                "--pretrained": None if saved.get("pretrained") else known.pretrained,
            },
            {
                "--task": saved["task"],
                "--variant": saved.get("variant"),
                "--object": objects,
                "--teachers": objects if saved.get("teachers") else None,
                "--robot": "the run's hand",
                "--prior": saved.get("prior"),
                "--pretrained": saved.get("pretrained"),
            },
        )
        inputs = {
            key: _run.resumed_input(run_dir, f"--{key}", getattr(known, key), saved[key], saved.get(f"{key}_sha256"))
            for key in ("prior", "pretrained")
            if saved.get(key)
        }
        defaults = TrainArgs(
            task=saved["task"],
            teachers=",".join(saved["teachers"]) if saved.get("teachers") else None,  # as --teachers takes them
            variant=saved.get("variant"),
            prior=inputs.get("prior"),
            pretrained=inputs.get("pretrained"),
            seed=saved.get("seed"),
            name=saved.get("name", ""),
            env=config_io.env_cfg_from_dict(saved["env"], what=f"{run_dir}/config.yaml env"),
            agent=config_io.from_plain(AgentCfg, saved["agent"], what=f"{run_dir}/config.yaml agent"),
        )
        return defaults, (run_dir, saved)
    preset = config_io.load_preset(known.preset, {"task", "teachers", "object", "env", "agent"})
    task = known.task or preset.get("task", "InHandAnyPose")
    teachers = known.teachers or preset.get("teachers")
    obj = known.object or preset.get("object")
    objects = resolve_objects(teachers) if teachers else (resolve_objects(obj) if obj else None)
    kwargs = {"objects": objects} if objects else {}
    env_cfg = tacbpm_tasks.load_env_cfg(task, **kwargs)
    env_cfg = config_io.apply_overrides(env_cfg, preset.get("env", {}), what=f"preset {known.preset} env")
    agent = config_io.apply_overrides(AgentCfg(), preset.get("agent", {}), what=f"preset {known.preset} agent")
    return TrainArgs(task=task, teachers=teachers, object=obj, env=env_cfg, agent=agent), None


def _fit_env_to_prior(path: str, env_cfg: object) -> tuple[str, ...]:
    """Give an ``EnvCfg`` the taxel grids a taxel prior was distilled with (no change for a pads prior).

    Returns:
        The observation groups the prior's controller reads (:func:`tacbpm.runners.variants.prior_groups`).

    Raises:
        ValueError: If the config already has other grids than the prior's.
    """
    from tacbpm.checkpoints import read_checkpoint
    from tacbpm.runners.variants import prior_groups
    from tacbpm_tasks import TaxelCfg

    bundle = read_checkpoint(path)
    groups = prior_groups(bundle)
    if groups == ("student",):
        return groups
    saved = bundle["meta"]["config"]["env"]["tactile"]["taxels"]
    want = config_io.from_plain(TaxelCfg, saved, what=f"{path} taxel grid")
    if env_cfg.tactile.taxels is not None and env_cfg.tactile.taxels != want:
        raise ValueError(f"{path} reads taxel grids {want}; the env config has {env_cfg.tactile.taxels}")
    env_cfg.tactile.taxels = want
    return groups


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    """Parse the command line into a fully resolved :class:`TrainArgs`.

    Raises:
        ValueError: Invalid values (the message names the field).
    """
    from tacbpm_tasks import resolve_objects

    argv = sys.argv[1:] if argv is None else argv
    default, resumed = _defaults(argv)
    args = tyro.cli(TrainArgs, prog="tacbpm-train", default=default, args=argv, description=__doc__)
    args.prior, args.pretrained = (zoo.resolve(p) if p else p for p in (args.prior, args.pretrained))
    env_cfg = args.env
    if env_cfg.task != args.task:
        env_cfg = dataclasses.replace(env_cfg, task=args.task)
    args.apply_shortcuts(env_cfg, args.agent)
    if args.robot is not None:
        import tacbpm_tasks

        env_cfg.scene.robot = tacbpm_tasks.load_hand_spec(args.robot)
    if args.teachers and not args.resume:
        env_cfg.scene.objects = resolve_objects(args.teachers)
        env_cfg.curriculum.per_object = True  # one goal curriculum per teacher partition
    if args.prior and args.variant is None:
        args.variant = "main"
    if args.variant and args.teachers:
        raise ValueError("--teachers trains sphere specialists; it does not combine with --variant/--prior")
    args.env = env_cfg
    import tacbpm_tasks

    for name in env_cfg.scene.objects:
        tacbpm_tasks.get_object(name)
    env_cfg.validate()
    partitions = len(env_cfg.scene.objects) if args.teachers else 1
    check_partitions(env_cfg.scene.num_envs, partitions, "teachers (--teachers)")
    if args.variant and not args.resume:  # resolved before config.yaml is written; a resume keeps what it saved
        from tacbpm.checkpoints import read_checkpoint
        from tacbpm.runners.variants import resolve_agent

        teacher = read_checkpoint(args.pretrained, map_location="cpu") if args.pretrained else None
        teacher = teacher if args.variant == "pretrained-actor" else None
        # a taxel prior reads the grids it was distilled with: the env gets them, the actor reads them
        groups = _fit_env_to_prior(args.prior, env_cfg) if args.prior else ("student",)
        args.agent = resolve_agent(args.variant, args.agent, teacher, groups)
    _run.apply_auto_num_envs(
        args,
        env_cfg,
        num_steps=args.agent.num_steps_per_env,
        step=partitions,
        valid=lambda n: args.agent.validate(n // partitions),
    )
    args.agent.validate(env_cfg.scene.num_envs // partitions)
    for key in ("prior", "pretrained"):  # recorded absolute: a resume from another folder finds them
        if getattr(args, key):
            setattr(args, key, str(Path(getattr(args, key)).resolve()))
    if resumed is not None:
        run_dir, saved = resumed
        resolved = {"task": args.task, "variant": args.variant, "env": config_io.to_plain(env_cfg)}
        _run.refuse_resolved_changes(run_dir, saved, resolved, RESUME_FIXED)
    return args


RESUME_FIXED = ("task", "variant", "env.task", "env.scene.objects", "env.scene.robot")
"""What a resumed run keeps whatever the flags say (its inputs, ``prior``/``pretrained``, by content)."""


def prepare(args: TrainArgs, *, command: str | None = None) -> Callable[[], Path]:
    """Build and check everything a run needs; returns ``start`` (train; returns the run folder).

    The run lifecycle is :func:`tacbpm.cli._run.start_run`'s: a run that cannot start leaves no folder, a
    failed resume leaves its run untouched, and the resolved config is written once the run is built.

    Args:
        args: The parsed arguments.
        command: The command line to record (default: this process's).

    Raises:
        ValueError, KeyError, OSError: Bad input (named in the message).
    """
    import tacbpm_tasks
    from tacbpm.files import file_sha256
    from tacbpm.runners import PpoRunner
    from tacbpm.runners.multi_teacher_runner import MultiTeacherRunner

    teachers = list(args.env.scene.objects) if args.teachers else None
    hashes = {f"{key}_sha256": file_sha256(path) for key in ("prior", "pretrained") if (path := getattr(args, key))}
    config = args.run_config(
        command,
        teachers=teachers,
        variant=args.variant,
        prior=args.prior,
        pretrained=args.pretrained,
        **hashes,
        env=args.env,
        agent=args.agent,
    )

    def build(run_dir: Path | None, checkpoint: Path | None) -> object:
        env = tacbpm_tasks.make_from_cfg(args.env)
        log_dir, run_name = (str(run_dir), run_dir.name) if run_dir is not None else (None, "")
        run_config = config_io.to_plain(config)
        common = {"log_dir": log_dir, "device": env.device, "run_config": run_config, "progress": args.progress}
        if args.teachers:
            return MultiTeacherRunner(env, args.agent, **common)
        if not args.variant:
            return PpoRunner(env, ppo_train_dict(args.agent, env, run_name=run_name), **common)
        from tacbpm.runners.variants import build_downstream

        run_env, train_cfg, init_hook = build_downstream(
            args.variant,
            env,
            args.agent,
            prior=args.prior,
            pretrained=args.pretrained,
            run_name=run_name,
            resolved=True,
        )
        runner = PpoRunner(run_env, train_cfg, **common)
        if checkpoint is None:
            init_hook(runner)
        return runner

    default_name = "teachers" if args.teachers else (args.variant or "")
    return args.start(name=default_name, config=config, build=build, budget=args.agent)


def run(args: TrainArgs) -> Path:
    """Train; returns the run folder."""
    return prepare(args)()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-train``: one line and exit 2 for bad input, also after parsing."""
    command = None if argv is None else _run.command_line("tacbpm-train", argv)
    return run_cli("tacbpm-train", lambda: prepare(parse_args(argv), command=command))


if __name__ == "__main__":
    sys.exit(main())
