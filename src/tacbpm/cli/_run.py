"""The CLI glue the training commands share: their flags, the run lifecycle, resume rules, the error boundary.

The config dialect, presets and run folders this builds on are :mod:`tacbpm.config_io`.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from tacbpm.config_io import dump_yaml, to_plain
from tacbpm.runners.budget import Budget
from tacbpm.runs import claim_exact_run_dir, claim_run_dir, config_path, discard_unstarted, resolve_resume

if TYPE_CHECKING:
    from tacbpm.runners.stop import RunInterrupted


def command_line(prog: str | None = None, argv: list[str] | None = None) -> str:
    """The command of this run (stored in the run config): ``prog argv`` when called in-process, else sys.argv."""
    if argv is None:
        return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
    return " ".join([prog or Path(sys.argv[0]).name, *argv])


def refuse_resume_changes(run_dir: Path, given: dict[str, object], saved: dict[str, object]) -> None:
    """``--resume`` with a flag it cannot apply (another object set, task, preset): one error, never ignored.

    ``given`` maps each such flag to its value on the command line (``None``: not given), ``saved`` to what
    the run was started with; a flag that repeats the run's own value is fine.

    Raises:
        ValueError: If a given flag differs from the run's.
    """
    if given.get("--preset") is not None:
        raise ValueError(
            f"--resume {run_dir} continues the run with its saved config; --preset applies to new runs only "
            "(override single values with --env.*/--agent.* flags, or start a new run)"
        )
    for flag, value in given.items():
        if flag != "--preset" and value is not None and value != saved.get(flag):
            shown, old = (",".join(v) if isinstance(v, list) else v for v in (value, saved.get(flag)))
            was = f"with {flag} {old}" if old is not None else f"without {flag}"
            raise ValueError(
                f"--resume {run_dir}: the run was started {was}; {flag} {shown} cannot change a resumed run "
                "(start a new run for it)"
            )


def refuse_resolved_changes(run_dir: Path, saved: dict, resolved: dict, keys: tuple[str, ...]) -> None:
    """After every flag is applied: what defines a resumed run must be what it was started with.

    :func:`refuse_resume_changes` reads the shortcut flags; this compares the resolved config, so
    ``--env.scene.objects block_03`` cannot move a sphere teacher to another object either.

    Args:
        run_dir: The resumed run (for the message).
        saved: Its newest config segment.
        resolved: The config this resume would record (plain, :func:`to_plain`).
        keys: Dotted keys to compare (``env.scene.objects``).

    Raises:
        ValueError: If one of them differs.
    """

    def dig(data: Any, key: str) -> Any:
        for part in key.split("."):
            data = data.get(part) if isinstance(data, dict) else None
        return to_plain(data)

    for key in keys:
        old, new = dig(saved, key), dig(resolved, key)
        if old != new:
            raise ValueError(
                f"--resume {run_dir}: {key} is {new} with these flags, the run was started with {old}; it cannot "
                "change in a resumed run (start a new run for it)"
            )


def resumed_input(run_dir: Path, flag: str, given: str | None, saved_path: str | None, saved_hash: str | None) -> str:
    """The file (prior bundle, pretrained actor) a resumed run reads, found again if it moved.

    A run records such a file by absolute path and SHA-256. Resumed, it reads the recorded path; a ``flag``
    given again is accepted when it is the same file by content (a moved or copied prior), and it must be
    given when the recorded path is gone (or was recorded relative to another folder by an older version).

    Returns:
        The path to read (absolute).

    Raises:
        ValueError: If the given file's content differs from the recorded one, or the file is not found.
    """
    from tacbpm.files import file_sha256

    recorded = f"{flag} {saved_path}" + (f" (sha256 {saved_hash[:12]}…)" if saved_hash else "")
    if given is None:
        if saved_path is None or not Path(saved_path).is_file():
            raise ValueError(
                f"--resume {run_dir}: the run reads {recorded}, which is not there (moved, or recorded relative to "
                f"the folder it was started in); pass {flag} <its path now>"
            )
        if saved_hash and file_sha256(saved_path) != saved_hash:
            raise ValueError(f"--resume {run_dir}: {saved_path} changed since the run started ({recorded})")
        return str(Path(saved_path).resolve())
    path = Path(given)
    if not path.is_file():
        raise FileNotFoundError(f"{flag} {given}: no such file")
    if saved_hash and file_sha256(path) != saved_hash:
        raise ValueError(
            f"--resume {run_dir}: {flag} {given} is not the file the run was started with ({recorded}); a resumed "
            "run keeps its inputs (start a new run for another)"
        )
    if (
        not saved_hash
        and saved_path is not None
        and Path(saved_path).is_file()
        and path.resolve() != Path(saved_path).resolve()
    ):
        raise ValueError(f"--resume {run_dir}: the run reads {recorded}; {flag} {given} cannot change it")
    return str(path.resolve())


USER_ERRORS = (ValueError, KeyError, OSError)
"""What bad input and a hostile machine raise (unknown names, invalid values, missing or corrupt files,
permissions, a full disk): the CLIs print it in one line and exit 2."""


def error_line(err: BaseException) -> str:
    """A user error as the one line the CLIs print (an OS error names its file, a full disk as such)."""
    from tacbpm.files import describe_os_error

    if isinstance(err, OSError):
        return describe_os_error(err)
    if isinstance(err, KeyError) and len(err.args) == 1 and isinstance(err.args[0], str) and " " in err.args[0]:
        return err.args[0]  # a message (unknown object, task), not repr-quoted
    if isinstance(err, KeyError):
        return f"missing key {err}"  # a config without a key it needs
    return str(err)


def run_cli(prog: str, prepare: Callable[[], Callable[[], object]]) -> int:
    """Run a CLI in two phases behind one error boundary; returns the exit code.

    ``prepare()`` parses, validates and builds everything (any user error: one line, exit 2, nothing
    written) and returns ``start``, the long part, in which only file-system errors (a full disk,
    permissions) are reported as one line; anything else there is a bug and keeps its traceback.
    SIGINT, SIGTERM and SIGHUP end either phase with one line and 128 + the signal (130, 143, 129); during training the
    first one lets the iteration in flight finish and saves it (:mod:`tacbpm.runners.stop`).
    """
    from tacbpm.runners.stop import RunInterrupted, interrupting_signals

    with interrupting_signals():
        try:
            start = prepare()
        except USER_ERRORS as err:
            print(f"{prog}: error: {error_line(err)}", file=sys.stderr)
            return 2
        except RuntimeError as err:  # the environment's buffers on a small GPU
            return _out_of_memory(prog, err)
        except (RunInterrupted, KeyboardInterrupt) as err:
            signum = err.signum if isinstance(err, RunInterrupted) else signal.SIGINT
            print(f"{prog}: {signal.Signals(signum).name} before the run started; nothing was saved", file=sys.stderr)
            return 128 + signum
        try:
            start()
        except RuntimeError as err:
            return _out_of_memory(prog, err)
        except (RunInterrupted, KeyboardInterrupt) as err:
            err = err if isinstance(err, RunInterrupted) else RunInterrupted(signal.SIGINT)
            print(f"{prog}: {interrupted_line(prog, err)}", file=sys.stderr)
            return err.exit_code
        except OSError as err:  # a full disk, permissions: checkpoints, logs, the git snapshot, tables
            print(f"{prog}: error: {error_line(err)}", file=sys.stderr)
            return 2
    return 0


def _out_of_memory(prog: str, err: RuntimeError) -> int:
    """One line and exit 2 for torch's or Warp's out-of-device-memory error (what fits instead); re-raise others."""
    from tacbpm.memory import is_out_of_memory, out_of_memory_line

    if not is_out_of_memory(err):
        raise err
    print(f"{prog}: error: {out_of_memory_line(err)}", file=sys.stderr)
    return 2


def interrupted_line(prog: str, err: RunInterrupted) -> str:
    """``stopped by SIGTERM; saved <run>/model_12.pt; continue with: <prog> --resume <run>``."""
    from tacbpm.checkpoints import latest_checkpoint

    if err.checkpoint is not None:
        return f"{err}; saved {err.checkpoint}; continue with: {prog} --resume {err.checkpoint.parent}"
    run_dir = err.run_dir
    try:
        newest = latest_checkpoint(run_dir) if run_dir is not None else None
    except FileNotFoundError:
        newest = None
    if newest is None:
        return f"{err} at once, before a checkpoint of this run was saved"
    return f"{err} at once; the newest checkpoint is {newest}; continue with: {prog} --resume {run_dir}"


def start_run(
    *,
    resume: str | None,
    log_root: str,
    task: str,
    name: str,
    distributed: bool,
    seed: int,
    config: dict,
    build: Callable[[Path | None, Path | None], Any],
    budget: Budget,
    run_dir: str | None = None,
) -> Callable[[], Path | None]:
    """The lifecycle every training CLI shares, up to the training itself; returns ``start`` (trains).

    Rank 0 claims a new run folder (:func:`claim_run_dir`, or ``run_dir`` itself: :func:`claim_exact_run_dir`)
    or takes the resumed one, ``build(run_dir,
    checkpoint)`` makes the environment and the runner, a resumed checkpoint is loaded, stale ``*.tmp`` files
    of a killed save are removed, and only then is the config segment written (``config.yaml``; a resume adds
    ``config.<k>.yaml``). A new run that fails or is interrupted before its first checkpoint removes its
    folder; a failed resume leaves its run untouched.

    Raises:
        ValueError, KeyError, OSError: Bad input (named in the message).
    """
    from tacbpm.files import RunLock, remove_stale_tmp
    from tacbpm.runners.checkpoint import seed_everything
    from tacbpm.runners.stop import RunInterrupted

    if resume and run_dir:
        raise ValueError("--run-dir names a new run's folder; --resume continues an existing one (give one of them)")
    rank = int(os.getenv("RANK", "0")) if distributed else 0
    checkpoint, claimed, lock, run_dir_given = None, None, None, run_dir
    if resume:
        run_dir, checkpoint = resolve_resume(resume)
    elif rank > 0:
        run_dir = None  # only rank 0 writes a run folder
    else:
        run_dir, top = claim_exact_run_dir(run_dir) if run_dir else claim_run_dir(log_root, task, name)
        claimed = run_dir
    try:
        if run_dir is not None and rank == 0:
            lock = RunLock(run_dir)  # one writer per run: a second --resume of a live run stops here
            if checkpoint is not None:  # read again under the lock: a writer that just ended may have saved since
                run_dir, checkpoint = resolve_resume(resume, quiet=True)
        seed_everything(seed)
        runner = build(run_dir if rank == 0 else None, checkpoint)
        if checkpoint is not None:
            runner.load(str(checkpoint), resume=True)
        done = checkpoint is not None and budget.reached(
            iterations=runner.current_learning_iteration, env_steps=runner.env_steps
        )
        if rank == 0 and not done:
            for stale in remove_stale_tmp(run_dir):
                print(f"removed {stale.name}, left by an interrupted save", file=sys.stderr)
            dump_yaml(config_path(run_dir, new=True), config)
    except BaseException:
        if claimed is not None and (lock is not None or not run_dir_given):  # never a folder another run holds
            discard_unstarted(claimed, top)
        if lock is not None:
            lock.release()
        raise
    if done:
        if lock is not None:
            lock.release()
        print(
            f"{run_dir} already reached its budget ({done}); nothing to train and nothing written (raise the "
            "budget, e.g. --max-iterations, to continue it)"
        )
        return lambda: run_dir
    if checkpoint is not None:
        print(f"resuming {run_dir} from {checkpoint.name} (next iteration {runner.current_learning_iteration})")

    def start() -> Path | None:
        try:
            runner.learn(budget.max_iterations, budget.max_env_steps, budget.max_wall_time)
        except BaseException as err:
            if isinstance(err, RunInterrupted):
                err.run_dir = run_dir  # for the line that says where to continue
            if claimed is not None:
                discard_unstarted(claimed, top)  # only while it holds no checkpoint
            raise
        finally:
            if lock is not None:
                lock.release()
        if run_dir is not None:
            print(f"run folder: {run_dir}")
        return run_dir

    return start


@dataclasses.dataclass(kw_only=True)
class RunArgs:
    """The flags every training CLI shares: the task, where the run goes, resuming, devices, budget shortcuts."""

    task: str = "InHandAnyPose"
    """Registered task id."""
    num_envs: int | Literal["auto"] | None = None
    """Shortcut for --env.scene.num-envs; 'auto': the most worlds, up to the config's, that fit the free GPU memory."""
    device: str | None = None
    """Shortcut for --env.scene.device (also the training device): cpu or cuda:N."""
    seed: int | None = None
    """Seed of the run (networks, environment, noise); same seed on CPU gives the same first iteration."""
    max_iterations: int | None = None
    """Shortcut for the budget's max-iterations (--agent.max-iterations, --distill.max-iterations)."""
    resume: str | None = None
    """Run folder (or checkpoint file) to continue from."""
    preset: str | None = None
    """Preset applied before the flags: a name among the package's presets (tacbpm/presets) or a YAML path."""
    name: str = ""
    """Suffix of the run folder name."""
    log_root: str = "runs"
    """Parent folder of runs/<task>/<timestamp>_<name>/."""
    run_dir: str | None = None
    """The new run's exact folder instead of <log-root>/<task>/<stamp>_<name>/ (for a tool that records where a run
    goes before it starts, as tacbpm-pipeline does); one holding checkpoints is refused: --resume it."""
    progress: bool = True
    """Show the progress bar."""
    distributed: bool = False
    """One simulation per process under torchrun (NCCL on GPU, gloo on CPU); rank 0 logs and checkpoints."""

    def apply_shortcuts(self, env_cfg: Any, budget: Any) -> None:
        """Apply the shortcut flags to an ``EnvCfg`` and a budget (an ``AgentCfg`` or ``DistillCfg``).

        ``--num-envs``/``--device``/``--seed`` go to the env, torchrun's per-rank settings too, and
        ``--max-iterations`` to the budget; ``seed`` becomes the env's.
        """
        if isinstance(self.num_envs, int):
            env_cfg.scene.num_envs = self.num_envs
        if self.device is not None:
            env_cfg.scene.device = self.device
        if self.seed is not None:
            env_cfg.scene.seed = self.seed
        if self.distributed:
            apply_distributed(env_cfg)
        if self.max_iterations is not None:
            budget.max_iterations = self.max_iterations
        self.seed = env_cfg.scene.seed

    def run_config(self, command: str | None, **fields: Any) -> dict:
        """The config a run records: task, seed, name and command line (default: this process's), then ``fields``."""
        return {"task": self.task, "seed": self.seed, "name": self.name, "command": command or command_line(), **fields}

    def start(self, *, name: str, config: dict, build: Callable[..., Any], budget: Any) -> Callable[[], Path | None]:
        """:func:`start_run` with this run's folder, resume, seed and ranks, and ``budget``'s limits."""
        return start_run(
            resume=self.resume,
            log_root=self.log_root,
            task=self.task,
            name=self.name or name,
            distributed=self.distributed,
            seed=self.seed,
            config=config,
            build=build,
            budget=Budget.of(budget),
            run_dir=self.run_dir,
        )


def apply_auto_num_envs(
    args: RunArgs, env_cfg: Any, *, num_steps: int, step: int, valid: Callable[[int], None]
) -> None:
    """``--num-envs auto``: the env's world count becomes the most that fit (:func:`tacbpm.memory.fit_num_envs`).

    ``valid(n)`` raises ``ValueError`` for a count the rest of the config refuses (batch sizes). A given count on the
    CPU is checked against the host's memory (:func:`tacbpm.memory.check_host_memory`).
    """
    from tacbpm.memory import check_host_memory, fit_num_envs

    if args.num_envs != "auto":
        check_host_memory(env_cfg.scene.device, env_cfg.scene.num_envs, num_steps=num_steps)
        return

    def ok(n: int) -> bool:
        try:
            valid(n)
        except ValueError:
            return False
        return True

    scene = env_cfg.scene
    scene.num_envs, line = fit_num_envs(scene.device, scene.num_envs, num_steps=num_steps, step=step, valid=ok)
    print(line, flush=True)


def apply_distributed(env_cfg: Any) -> int:
    """Per-rank settings of a ``--distributed`` run under torchrun (on an ``EnvCfg``); returns the rank.

    Each rank simulates its own worlds on ``cuda:{LOCAL_RANK}`` (GPU) with seed + rank; the networks are
    broadcast from rank 0, so the seeds only change the experience.

    Raises:
        ValueError: Outside torchrun (``WORLD_SIZE`` < 2).
    """
    import os

    rank, local = int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))
    if int(os.getenv("WORLD_SIZE", "1")) < 2:
        raise ValueError("--distributed needs torchrun (WORLD_SIZE >= 2)")
    if env_cfg.scene.device.startswith("cuda"):
        env_cfg.scene.device = f"cuda:{local}"
    env_cfg.scene.seed += rank
    return rank
