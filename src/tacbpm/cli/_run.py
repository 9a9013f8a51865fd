"""Run folders and config files shared by the command-line tools.

This is where the method (``tacbpm``) meets the simulation (``tacbpm_tasks``): the CLI builds the
environment config from the task registry, merges presets and flags, dumps the resolved config to
the run folder before the runner is built (rsl_rl's PPO pops keys from its dict), and reloads it on
``--resume``.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import os
import re
import shutil
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import dacite
import yaml

if TYPE_CHECKING:
    from tacbpm.runners.stop import RunInterrupted

T = TypeVar("T")
_DACITE = dacite.Config(strict=True, cast=[tuple])


def claim_run_dir(log_root: str, task: str, name: str) -> tuple[Path, Path]:
    """Create ``<log_root>/<task>/<timestamp>_<name>/`` exclusively; returns it and the topmost folder made.

    Two runs started in the same second with the same ``--name`` (a sweep) get two folders: the second
    finds the first's taken (``mkdir`` fails atomically) and takes ``<stamp>_<name>-1``. A run that fails
    before its first checkpoint removes its folder again (:func:`discard_unstarted`).

    Raises:
        ValueError: If ``name`` is not one folder name (``a/b``).
        PermissionError: If the log root cannot be written.
        NotADirectoryError: If a file stands where the log root should be.
    """
    if name and (Path(name).name != name or name in (".", "..") or "\\" in name):
        raise ValueError(
            f"--name {name!r}: a run name is one folder name (no '/', '\\' or '..'); use --log-root for where"
        )
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    base = f"{stamp}_{name}" if name else stamp
    parent = check_writable_dir(Path(log_root) / task, "--log-root")
    missing = [q for q in (parent, *parent.parents) if not q.exists()]  # made here, the topmost last
    parent.mkdir(parents=True, exist_ok=True)
    for k in range(10_000):
        run_dir = parent / (base if k == 0 else f"{base}-{k}")
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        return run_dir, missing[-1] if missing else run_dir
    raise FileExistsError(f"{parent}: 10000 runs named {base} already")


def check_writable_dir(path: str | Path, flag: str) -> Path:
    """Check, before any work, that files can be written in folder ``path`` (created later, when needed).

    Raises:
        NotADirectoryError: If a file stands where the folder (or one above it) should be.
        PermissionError: If the folder, or the nearest existing folder above it, is not writable.
    """
    p = Path(path)
    existing = next(q for q in (p, *p.parents) if q.exists() or q == Path(q.anchor))
    if not existing.is_dir():
        raise NotADirectoryError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(f"{flag} {path}: {existing} is not writable (choose another {flag})")
    return p


def discard_unstarted(run_dir: Path, top: Path) -> bool:
    """Remove a run folder this process created if the run never wrote a checkpoint; returns whether it did.

    The folders above it that :func:`claim_run_dir` made (``top`` down to it) go too while they are empty.
    """
    if not run_dir.is_dir() or any(run_dir.glob("model_*.pt")):
        return False
    shutil.rmtree(run_dir, ignore_errors=True)
    folder = run_dir.parent
    while folder != top.parent and folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent
    return True


def config_path(run_dir: Path, *, new: bool) -> Path:
    """The newest ``config[.<k>].yaml`` of a run folder, or (``new``) the next free one.

    The first start writes ``config.yaml``; every resume adds ``config.<k>.yaml`` (with its own command
    line) and never rewrites an earlier one. An empty or unreadable newest segment (written by a version
    without atomic writes when the disk filled up) is passed over for the one before it, with a note.
    """
    segments = [run_dir / "config.yaml"]
    while (run_dir / f"config.{len(segments)}.yaml").exists():
        segments.append(run_dir / f"config.{len(segments)}.yaml")
    if new:
        return run_dir / ("config.yaml" if not segments[0].exists() else f"config.{len(segments)}.yaml")
    for path in reversed(segments[1:]):
        try:
            if isinstance(parse_yaml(path.read_text()), dict):
                return path
        except (OSError, yaml.YAMLError):
            pass
        print(f"{path} is empty or unreadable (a write cut short); using the segment before it", file=sys.stderr)
    return segments[0]


def to_plain(obj: Any) -> Any:
    """Dataclasses and tuples -> dicts and lists (YAML-safe)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v) for v in obj]
    return obj


def deep_merge(base: dict, update: dict, path: str = "") -> dict:
    """``base`` with ``update`` merged in recursively (``update`` wins)."""
    out = copy.deepcopy(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value, f"{path}{key}.")
        else:
            out[key] = copy.deepcopy(value)
    return out


def from_plain(cls: type[T], data: dict, *, what: str) -> T:
    """Build a config dataclass from plain data; unknown keys and wrong types are named in the error.

    Raises:
        ValueError: If ``data`` does not fit ``cls``.
    """
    try:
        return dacite.from_dict(cls, data, config=_DACITE)
    except dacite.UnexpectedDataError as err:
        raise ValueError(f"{what}: unknown key(s) {sorted(err.keys)}") from None
    except dacite.WrongTypeError as err:
        raise ValueError(f"{what}: '{err.field_path}' should be {err.field_type}, got {err.value!r}") from None
    except dacite.MissingValueError as err:
        raise ValueError(f"{what}: missing value for '{err.field_path}'") from None


def env_cfg_from_dict(data: dict, *, what: str) -> Any:
    """An ``EnvCfg`` from a saved config (run folder, checkpoint), earlier versions' keys upgraded first.

    Raises:
        ValueError: If ``data`` does not fit the schema.
    """
    from tacbpm_tasks import EnvCfg, upgrade_env_dict

    return from_plain(EnvCfg, upgrade_env_dict(data), what=what)


def apply_overrides(cfg: T, overrides: dict, *, what: str) -> T:
    """A copy of config ``cfg`` with a (partial) nested dict of overrides applied, strictly checked."""
    return from_plain(type(cfg), deep_merge(to_plain(cfg), overrides), what=what)


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``1e-6`` is a number, not the string PyYAML 1.1 makes of it."""


class _Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper that quotes every string :class:`_Loader` would read as a float (``'1234e56'``)."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
for _cls in (_Loader, _Dumper):
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def to_yaml(data: Any, **kwargs: Any) -> str:
    """Plain data as YAML text that :func:`parse_yaml` reads back as the same data."""
    return yaml.dump(data, Dumper=_Dumper, **kwargs)


def parse_yaml(text: str) -> Any:
    """YAML text as plain data (safe loading, ``1e-6`` read as a float)."""
    return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass


def load_yaml(path: str | Path) -> dict:
    """A YAML mapping from a file.

    Raises:
        FileNotFoundError: If the file is missing.
        ValueError: If it does not hold a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        data = parse_yaml(path.read_text()) or {}
    except yaml.YAMLError as err:
        from tacbpm.files import yaml_problem

        raise ValueError(f"{path}: not valid YAML ({yaml_problem(err)}); fix the file or start from a preset") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    return data


def dump_yaml(path: str | Path, data: dict) -> None:
    """Write plain data as YAML, whole or not at all (:func:`tacbpm.files.atomic_write`)."""
    from tacbpm.files import atomic_write

    atomic_write(path, to_yaml(to_plain(data), sort_keys=False))


PRESETS = Path(__file__).resolve().parents[1] / "presets"
"""The presets shipped with the package (``tacbpm/presets/<name>.yaml``)."""


def preset_path(name: str) -> Path:
    """A preset by file path or by name among the package's presets (:data:`PRESETS`).

    Raises:
        FileNotFoundError: If there is no such file or preset (the message lists the presets).
    """
    path = Path(name)
    if path.is_file():
        return path
    candidate = PRESETS / (name if name.endswith(".yaml") else f"{name}.yaml")
    if candidate.is_file():
        return candidate
    known = sorted(p.stem for p in PRESETS.glob("*.yaml"))
    raise FileNotFoundError(f"preset '{name}' not found (file path, or one of: {', '.join(known)})")


def read_preset(name: str) -> dict:
    """A preset's data with its ``base:`` chain merged in (the base first, each preset's keys over it).

    A key set to ``null`` removes the base's (``object: null`` in a preset of several teachers).

    Raises:
        FileNotFoundError: If the preset or a base is not found.
        ValueError: If the YAML is invalid or the bases form a cycle.
    """
    chain, data = [], {}
    while name is not None:
        path = preset_path(name)
        if path.resolve() in chain:
            raise ValueError(f"preset {name}: its base: chain is a cycle ({' -> '.join(p.stem for p in chain)})")
        chain.append(path.resolve())
        layer = load_yaml(path)
        name = layer.pop("base", None)
        data = deep_merge(layer, data) if data else layer
    return _drop_nulls(data)


def _drop_nulls(tree: dict) -> dict:
    return {k: _drop_nulls(v) if isinstance(v, dict) else v for k, v in tree.items() if v is not None}


def command_line(prog: str | None = None, argv: list[str] | None = None) -> str:
    """The command of this run (stored in the run config): ``prog argv`` when called in-process, else sys.argv."""
    if argv is None:
        return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
    return " ".join([prog or Path(sys.argv[0]).name, *argv])


def resolve_resume(path: str, *, quiet: bool = False) -> tuple[Path, Path]:
    """(run folder, checkpoint) of ``--resume``: a checkpoint file, or a run folder's newest readable one.

    Newer checkpoints that do not load (a save cut short) are skipped with a note on stderr.

    Raises:
        FileNotFoundError: If there is no such folder/file or the folder holds no checkpoint.
        ValueError: If the checkpoint (or every checkpoint of the folder) is unreadable.
    """
    from tacbpm.checkpoints import newest_readable_checkpoint, read_checkpoint

    p = Path(path)
    if p.is_file():
        read_checkpoint(p)
        refuse_older_checkpoint(p)
        return p.parent, p
    if not p.is_dir():
        raise FileNotFoundError(f"--resume: no run folder or checkpoint at {p}")
    checkpoint, _, skipped = newest_readable_checkpoint(p)
    if not quiet:
        for why in skipped:
            print(f"--resume: skipping {why}; using {checkpoint.name}", file=sys.stderr)
    return p, checkpoint


def refuse_older_checkpoint(checkpoint: Path) -> None:
    """``--resume <run>/model_1.pt`` while ``model_2.pt`` loads: refused, since training on would overwrite it.

    Newer checkpoints that do not load (a save cut short, bit rot) are what a folder's resume skips anyway.

    Raises:
        ValueError: If a newer readable checkpoint exists in the checkpoint's folder.
    """
    from tacbpm.checkpoints import CHECKPOINT_RE, read_checkpoint

    match = CHECKPOINT_RE.search(checkpoint.name)
    if match is None:
        return
    newer = []
    for other in checkpoint.parent.glob("model_*.pt"):
        m = CHECKPOINT_RE.search(other.name)
        if m and int(m.group(1)) > int(match.group(1)):
            try:
                read_checkpoint(other)
            except ValueError:
                continue
            newer.append((int(m.group(1)), other.name))
    if newer:
        names = ", ".join(name for _, name in sorted(newer))
        raise ValueError(
            f"--resume {checkpoint}: the run has newer checkpoints ({names}) that training on from "
            f"{checkpoint.name} would overwrite; resume the run folder to continue from the newest, or copy "
            f"{checkpoint.name} into a folder of its own to branch from it"
        )


def saved_run(resume: str) -> tuple[Path, dict]:
    """(run folder, its newest config segment) of ``--resume``."""
    run_dir, _ = resolve_resume(resume, quiet=True)
    return run_dir, load_yaml(config_path(run_dir, new=False))


def load_preset(name: str | None, keys: set[str]) -> dict:
    """The preset ``--preset name`` (``{}`` without one), its top-level keys checked against ``keys``.

    Raises:
        FileNotFoundError: If there is no such preset.
        ValueError: If it has other top-level keys, or is not valid YAML.
    """
    preset = read_preset(name) if name else {}
    unknown = set(preset) - keys
    if unknown:
        raise ValueError(f"preset {name}: unknown top-level key(s) {sorted(unknown)}")
    return preset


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
    SIGINT and SIGTERM end either phase with one line and 128 + the signal (130, 143); during training the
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


def budget_reached(runner: Any, budget: tuple[int, int, float]) -> str:
    """Why a resumed runner has nothing left to train (``3 of 3 iterations``), or ``""``."""
    max_iterations, max_env_steps, _ = budget
    if runner.current_learning_iteration >= max_iterations:
        return f"{runner.current_learning_iteration} of {max_iterations} iterations"
    if max_env_steps and runner.env_steps >= max_env_steps:
        return f"{runner.env_steps} of {max_env_steps} env steps"
    return ""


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
    budget: tuple[int, int, float],
) -> Callable[[], Path | None]:
    """The lifecycle every training CLI shares, up to the training itself; returns ``start`` (trains).

    Rank 0 claims a new run folder (:func:`claim_run_dir`) or takes the resumed one, ``build(run_dir,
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

    rank = int(os.getenv("RANK", "0")) if distributed else 0
    checkpoint, claimed, lock = None, None, None
    if resume:
        run_dir, checkpoint = resolve_resume(resume)
    elif rank > 0:
        run_dir = None  # only rank 0 writes a run folder
    else:
        run_dir, top = claim_run_dir(log_root, task, name)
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
        done = checkpoint is not None and budget_reached(runner, budget)
        if rank == 0 and not done:
            for stale in remove_stale_tmp(run_dir):
                print(f"removed {stale.name}, left by an interrupted save", file=sys.stderr)
            dump_yaml(config_path(run_dir, new=True), config)
    except BaseException:
        if lock is not None:
            lock.release()
        if claimed is not None:
            discard_unstarted(claimed, top)
        raise
    if done:
        if lock is not None:
            lock.release()
        print(f"{run_dir} already reached its budget ({done}); nothing to train and nothing written (raise the "
              "budget, e.g. --max-iterations, to continue it)")  # fmt: skip
        return lambda: run_dir
    if checkpoint is not None:
        print(f"resuming {run_dir} from {checkpoint.name} (next iteration {runner.current_learning_iteration})")

    def start() -> Path | None:
        try:
            runner.learn(*budget)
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
    progress: bool = True
    """Show the progress bar."""
    distributed: bool = False
    """One simulation per process under torchrun (NCCL on GPU, gloo on CPU); rank 0 logs and checkpoints."""

    def apply_shortcuts(self, env: Any, budget: Any) -> None:
        """Apply the shortcut flags to an ``EnvCfg`` and a budget (an ``AgentCfg`` or ``DistillCfg``).

        ``--num-envs``/``--device``/``--seed`` go to the env, torchrun's per-rank settings too, and
        ``--max-iterations`` to the budget; ``seed`` becomes the env's.
        """
        if isinstance(self.num_envs, int):
            env.scene.num_envs = self.num_envs
        if self.device is not None:
            env.scene.device = self.device
        if self.seed is not None:
            env.scene.seed = self.seed
        if self.distributed:
            apply_distributed(env)
        if self.max_iterations is not None:
            budget.max_iterations = self.max_iterations
        self.seed = env.scene.seed

    def run_config(self, command: str | None, **fields: Any) -> dict:
        """The config a run records: task, seed, name and command line (default: this process's), then ``fields``."""
        return {"task": self.task, "seed": self.seed, "name": self.name, "command": command or command_line(), **fields}

    def start(self, *, name: str, config: dict, build: Callable[..., Any], budget: Any) -> Callable[[], Path | None]:
        """:func:`start_run` with this run's folder, resume, seed and ranks, and ``budget``'s limits."""
        return start_run(
            resume=self.resume, log_root=self.log_root, task=self.task, name=self.name or name,
            distributed=self.distributed, seed=self.seed, config=config, build=build,
            budget=(budget.max_iterations, budget.max_env_steps, budget.max_wall_time),
        )  # fmt: skip


def apply_auto_num_envs(args: RunArgs, env: Any, *, num_steps: int, step: int, valid: Callable[[int], None]) -> None:
    """``--num-envs auto``: the env's world count becomes the most that fit (:func:`tacbpm.memory.fit_num_envs`).

    ``valid(n)`` raises ``ValueError`` for a count the rest of the config refuses (batch sizes).
    """
    if args.num_envs != "auto":
        return
    from tacbpm.memory import fit_num_envs

    def ok(n: int) -> bool:
        try:
            valid(n)
        except ValueError:
            return False
        return True

    env.scene.num_envs, line = fit_num_envs(env.scene.device, env.scene.num_envs, num_steps=num_steps, step=step,
                                            valid=ok)  # fmt: skip
    print(line, flush=True)


def apply_distributed(env: Any) -> int:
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
    if env.scene.device.startswith("cuda"):
        env.scene.device = f"cuda:{local}"
    env.scene.seed += rank
    return rank
