"""``tacbpm-train``: PPO teachers (one sphere specialist, or eight in one simulation).

    tacbpm-train --task InHandAnyPose --object sphere_0.5 --num-envs 8192 --device cuda:0
    tacbpm-train --task InHandAnyPose --teachers spheres --num-envs 8192 --device cuda:0
    tacbpm-train --resume runs/InHandAnyPose/<run>                 # continue where it stopped
    tacbpm-train --preset teacher_sphere --agent.learning-rate 1e-4 --env.scene.num-envs 64

Precedence: task defaults < ``--preset`` (a YAML in ``cfg/``) < ``--env.*``/``--agent.*`` flags < the
shortcuts (``--num-envs``, ``--device``, ``--seed``, ``--max-iterations``). ``--resume`` starts from the
run's saved config instead of the task defaults; flags still override it (e.g. a larger budget).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from tacbpm.cli._run import apply_overrides, command_line, dump_yaml, from_plain, load_yaml, make_run_dir, preset_path
from tacbpm.config import AgentCfg, ppo_train_dict
from tacbpm_tasks.config import EnvCfg


@dataclass(kw_only=True)
class TrainArgs:
    """Train a PPO policy on a registered task."""

    task: str = "InHandAnyPose"
    """Registered task id."""
    object: str | None = None
    """Object(s): a catalog name, a comma list (strided over worlds), 'multi' or 'spheres'."""
    teachers: str | None = None
    """Eight-specialist mode: one policy per object of this list ('spheres' = scales 0.3 … 1.0), one simulation."""
    num_envs: int | None = None
    """Shortcut for --env.scene.num-envs."""
    device: str | None = None
    """Shortcut for --env.scene.device (also the training device): cpu or cuda:N."""
    seed: int | None = None
    """Seed of the run (networks, environment, noise); same seed on CPU gives the same first iteration."""
    max_iterations: int | None = None
    """Shortcut for --agent.max-iterations."""
    resume: str | None = None
    """Run folder (or checkpoint file) to continue from."""
    preset: str | None = None
    """YAML preset in cfg/ (name or path) applied before the flags."""
    name: str = ""
    """Suffix of the run folder name."""
    log_root: str = "runs"
    """Parent folder of runs/<task>/<timestamp>_<name>/."""
    progress: bool = True
    """Show the progress bar."""
    env: EnvCfg = field(default_factory=lambda: EnvCfg(task="InHandAnyPose"))
    agent: AgentCfg = field(default_factory=AgentCfg)


def _resolve_resume(path: str) -> tuple[Path, Path]:
    from tacbpm.runners.checkpoint import latest_checkpoint

    p = Path(path)
    if p.is_file():
        return p.parent, p
    if not p.is_dir():
        raise FileNotFoundError(f"--resume: no run folder or checkpoint at {p}")
    return p, latest_checkpoint(p)


def _defaults(argv: list[str]) -> TrainArgs:
    """Defaults before the flags: the saved config of a resumed run, or task defaults plus the preset."""
    import tacbpm_tasks
    from tacbpm_tasks.envs.in_hand_any_pose import resolve_objects

    pre = argparse.ArgumentParser(add_help=False)
    for flag in ("--task", "--object", "--teachers", "--resume", "--preset"):
        pre.add_argument(flag)
    known, _ = pre.parse_known_args(argv)
    if known.resume:
        run_dir, _ = _resolve_resume(known.resume)
        saved = load_yaml(run_dir / "config.yaml")
        return TrainArgs(
            task=saved["task"],
            teachers=saved.get("teachers"),
            seed=saved.get("seed"),
            name=saved.get("name", ""),
            env=from_plain(EnvCfg, saved["env"], what=f"{run_dir}/config.yaml env"),
            agent=from_plain(AgentCfg, saved["agent"], what=f"{run_dir}/config.yaml agent"),
        )
    preset = load_yaml(preset_path(known.preset)) if known.preset else {}
    unknown = set(preset) - {"task", "teachers", "object", "env", "agent"}
    if unknown:
        raise ValueError(f"preset {known.preset}: unknown top-level key(s) {sorted(unknown)}")
    task = known.task or preset.get("task", "InHandAnyPose")
    teachers = known.teachers or preset.get("teachers")
    obj = known.object or preset.get("object")
    objects = resolve_objects(teachers) if teachers else (resolve_objects(obj) if obj else None)
    kwargs = {"objects": objects} if objects else {}
    env = tacbpm_tasks.load_env_cfg(task, **kwargs)
    env = apply_overrides(env, preset.get("env", {}), what=f"preset {known.preset} env")
    agent = apply_overrides(AgentCfg(), preset.get("agent", {}), what=f"preset {known.preset} agent")
    return TrainArgs(task=task, teachers=teachers, object=obj, env=env, agent=agent)


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    """Parse the command line into a fully resolved :class:`TrainArgs`.

    Raises:
        ValueError: Invalid values (the message names the field).
    """
    from tacbpm_tasks.envs.in_hand_any_pose import resolve_objects

    argv = sys.argv[1:] if argv is None else argv
    args = tyro.cli(TrainArgs, default=_defaults(argv), args=argv, description=__doc__)
    env = args.env
    if env.task != args.task:
        env = dataclasses.replace(env, task=args.task)
    if args.num_envs is not None:
        env.scene.num_envs = args.num_envs
    if args.device is not None:
        env.scene.device = args.device
    if args.seed is not None:
        env.scene.seed = args.seed
    if args.max_iterations is not None:
        args.agent.max_iterations = args.max_iterations
    if args.teachers and not args.resume:
        env.scene.objects = resolve_objects(args.teachers)
    args.env = env
    args.seed = env.scene.seed
    env.validate()
    partitions = len(env.scene.objects) if args.teachers else 1
    if args.teachers and env.scene.num_envs % partitions:
        raise ValueError(f"--teachers: num_envs ({env.scene.num_envs}) must be a multiple of the {partitions} teachers")
    args.agent.validate(env.scene.num_envs // partitions)
    return args


def run(args: TrainArgs) -> Path:
    """Train; returns the run folder."""
    import tacbpm_tasks
    from tacbpm.runners import PpoRunner
    from tacbpm.runners.checkpoint import seed_everything
    from tacbpm.runners.multi_teacher_runner import MultiTeacherRunner

    if args.resume:
        run_dir, checkpoint = _resolve_resume(args.resume)
    else:
        run_dir = make_run_dir(args.log_root, args.task, args.name or ("teachers" if args.teachers else ""))
        checkpoint = None
    config = {
        "task": args.task,
        "teachers": list(args.env.scene.objects) if args.teachers else None,
        "seed": args.seed,
        "name": args.name,
        "command": command_line(),
        "env": args.env,
        "agent": args.agent,
    }
    dump_yaml(run_dir / "config.yaml", config)  # before the runner: rsl_rl pops keys from its dict
    seed_everything(args.seed)
    env = tacbpm_tasks.make_from_cfg(args.env)
    device = env.device
    if args.teachers:
        runner = MultiTeacherRunner(
            env, args.agent, log_dir=str(run_dir), device=device, run_config=to_jsonable(config), progress=args.progress
        )
    else:
        train_cfg = ppo_train_dict(args.agent, env.num_envs, run_name=run_dir.name)
        runner = PpoRunner(
            env, train_cfg, log_dir=str(run_dir), device=device, run_config=to_jsonable(config), progress=args.progress
        )
    if checkpoint is not None:
        runner.load(str(checkpoint), resume=True)
        print(f"resuming {run_dir} from {checkpoint.name} (next iteration {runner.current_learning_iteration})")
    runner.learn(args.agent.max_iterations, args.agent.max_env_steps)
    print(f"run folder: {run_dir}")
    return run_dir


def to_jsonable(config: dict) -> dict:
    """The run config as plain data (stored inside checkpoints)."""
    from tacbpm.cli._run import to_plain

    return to_plain(config)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tacbpm-train``."""
    try:
        args = parse_args(argv)
    except (ValueError, KeyError, FileNotFoundError) as err:
        print(f"tacbpm-train: error: {err}", file=sys.stderr)
        return 2
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
