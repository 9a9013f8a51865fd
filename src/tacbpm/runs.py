"""Run folders ``<log_root>/<task>/<stamp>_<name>/``: their files, claiming one, and what ``--resume`` continues.

- The files a run writes, named here once: checkpoints ``model_<it>.pt`` (:data:`CHECKPOINTS`,
  :func:`has_checkpoint`), config segments ``config[.<k>].yaml`` (:data:`CONFIGS`, :func:`config_path`), MCAP
  logs ``log[.<k>].mcap`` (:data:`LOGS`); :func:`record_files` lists a run's configs and logs.
- Claiming: :func:`claim_run_dir` (a new stamped folder), :func:`claim_exact_run_dir` (``--run-dir``),
  :func:`discard_unstarted` (a run that never saved leaves no folder), :func:`check_writable_dir`.
- Packing: :func:`pack` (files or bytes as one tar, atomically) and :func:`unpack` (read through, safely,
  optionally into a folder): how runs travel between machines and calls.
- Progress: :func:`run_finished` (its newest checkpoint reached its budget).
- Resuming: :func:`resolve_resume` (the folder and checkpoint of ``--resume``), :func:`refuse_older_checkpoint`,
  :func:`saved_run` (and its newest config segment).
"""

from __future__ import annotations

import datetime
import io
import os
import shutil
import sys
import tarfile
from collections.abc import Iterable
from pathlib import Path

import yaml

from tacbpm.checkpoints import CHECKPOINTS
from tacbpm.config_io import load_yaml, parse_yaml

CONFIGS = "config*.yaml"
"""A run's config segments: ``config.yaml``, then ``config.<k>.yaml`` per resume (:func:`config_path`)."""
LOGS = "log*.mcap"
"""A run's MCAP logs, one per segment."""


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether the folder holds a checkpoint (readable or not)."""
    return any(Path(run_dir).glob(CHECKPOINTS))


def run_finished(run_dir: str | Path) -> bool:
    """Whether the run's newest readable checkpoint reached its newest config segment's budget."""
    from tacbpm.checkpoints import newest_readable_checkpoint
    from tacbpm.runners.budget import Budget

    config = config_path(Path(run_dir), new=False)  # the newest segment's: a resume's flags (e.g. a larger budget)
    if not config.is_file():
        return False
    cfg = load_yaml(config)
    budget = Budget.of(cfg.get("agent") or cfg.get("distill"))
    try:
        _, ckpt, _ = newest_readable_checkpoint(run_dir)  # a save cut short is not the run's state
    except (FileNotFoundError, ValueError):  # no checkpoint yet, or none readable
        return False
    return bool(budget.reached(iterations=int(ckpt["iter"]) + 1, env_steps=int(ckpt.get("env_steps", 0))))


def record_files(run_dir: str | Path, *, logs: bool = True) -> list[Path]:
    """A run's config segments and (``logs``) MCAP logs, each kind in name order."""
    run = Path(run_dir)
    return [*sorted(run.glob(CONFIGS)), *(sorted(run.glob(LOGS)) if logs else [])]


def run_dir_name(name: str) -> str:
    """A new run folder's name: ``<stamp>_<name>`` (``2026-12-20_15-02-44_teachers``), the stamp alone without one."""
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return f"{stamp}_{name}" if name else stamp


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
    base = run_dir_name(name)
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


def claim_exact_run_dir(path: str | Path) -> tuple[Path, Path]:
    """Create the run folder ``path`` itself (``--run-dir``); returns it and the topmost folder made.

    For a caller that records where a run goes before the run starts (``tacbpm-pipeline``). A folder that is
    there without a checkpoint (its run was killed before its first save) is taken again; the run lock
    (:class:`tacbpm.files.RunLock`) then refuses it while another process still writes there.

    Raises:
        FileExistsError: If the folder holds checkpoints (``--resume`` it instead).
        PermissionError, NotADirectoryError: If it cannot be made.
    """
    p = Path(path)
    check_writable_dir(p, "--run-dir")
    missing = [q for q in (p, *p.parents) if not q.exists()]
    if has_checkpoint(p):
        raise FileExistsError(f"--run-dir {p} holds a run's checkpoints: --resume it, or choose another folder")
    p.mkdir(parents=True, exist_ok=True)
    return p, missing[-1] if missing else p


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
    if not run_dir.is_dir() or has_checkpoint(run_dir):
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


def resolve_resume(path: str, *, quiet: bool = False) -> tuple[Path, Path]:
    """(run folder, checkpoint) of ``--resume``: a checkpoint file, or a run folder's newest readable one.

    Newer checkpoints that do not load (a save cut short) are skipped with a note on stderr.

    Raises:
        FileNotFoundError: If there is no such folder/file or the folder holds no checkpoint.
        ValueError: If the checkpoint (or every checkpoint of the folder) is unreadable, or a file is not in a run
            folder.
    """
    from tacbpm.checkpoints import newest_readable_checkpoint, read_checkpoint

    p = Path(path)
    if p.is_file():
        read_checkpoint(p)
        if not (p.parent / "config.yaml").is_file():  # a loose file (a zoo entry, a dict): no run to continue
            raise ValueError(
                f"--resume {p}: not a run folder or a run's checkpoint (no config.yaml beside it in {p.parent}); "
                "give the run folder or its model_<it>.pt"
            )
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
    from tacbpm.checkpoints import CHECKPOINT_RE, read_checkpoint, run_checkpoints

    match = CHECKPOINT_RE.search(checkpoint.name)
    if match is None:
        return
    newer = []
    for it, other in run_checkpoints(checkpoint.parent):
        if it > int(match.group(1)):
            try:
                read_checkpoint(other)
            except ValueError:
                continue
            newer.append(other.name)
    if newer:
        names = ", ".join(newer)
        raise ValueError(
            f"--resume {checkpoint}: the run has newer checkpoints ({names}) that training on from "
            f"{checkpoint.name} would overwrite; resume the run folder to continue from the newest, or copy "
            f"{checkpoint.name} into a folder of its own to branch from it"
        )


def saved_run(resume: str) -> tuple[Path, dict]:
    """(run folder, its newest config segment) of ``--resume``."""
    run_dir, _ = resolve_resume(resume, quiet=True)
    return run_dir, load_yaml(config_path(run_dir, new=False))


def pack(path: str | Path, members: Iterable[tuple[str, Path | bytes]]) -> Path:
    """Write ``members`` (name in the tar, then a file or its bytes) as one uncompressed tar at ``path``.

    Atomic: the tar appears whole or not at all (written beside it, then renamed). A file keeps its mtime; a
    member given as bytes gets mtime 0.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tarfile.open(tmp, "w") as tar:
        for name, source in members:
            if isinstance(source, bytes):
                info = tarfile.TarInfo(name)
                info.size = len(source)
                tar.addfile(info, io.BytesIO(source))
            else:
                tar.add(source, arcname=name)
    tmp.replace(path)
    return path


def unpack(source: str | Path | bytes, dest: str | Path | None = None, *, keep_existing: bool = False) -> dict:
    """A tar's plain files by name, read through (``source``: its path or bytes); with ``dest``, also written there.

    Every member must be a plain file (or a folder) whose name stays inside ``dest`` (absolute names, ``..`` and
    links are refused). ``keep_existing`` leaves a file already in ``dest`` as it is.

    Returns:
        ``{name: bytes}`` of the files read, or with ``dest`` of the files written.

    Raises:
        ValueError: If the tar cannot be read or holds a member that is not a plain file inside its folder.
    """
    where = "the tar" if isinstance(source, bytes) else str(source)
    files: dict[str, bytes] = {}
    try:
        with tarfile.open(fileobj=io.BytesIO(source)) if isinstance(source, bytes) else tarfile.open(source) as tar:
            for member in tar:
                tarfile.data_filter(member, "/dest")  # absolute names, `..` and links out of the folder: refused
                if member.isdir():
                    continue
                data = tar.extractfile(member) if member.isfile() else None
                if data is None:
                    raise ValueError(f"{where}: {member.name} is not a plain file")
                files[member.name] = data.read()
    except (tarfile.TarError, OSError, EOFError) as err:
        raise ValueError(
            f"{where}: not a readable tar ({str(err).splitlines()[0] if str(err) else type(err).__name__})"
        ) from None
    if dest is None:
        return files
    written = {}
    for name, data in files.items():
        target = Path(dest) / name
        if keep_existing and target.exists():
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
        written[name] = data
    return written
