"""Files of a run that survive crashes and full disks: atomic writes, named write errors, the run lock.

The bottom layer of the package (no other ``tacbpm`` imports). Reading checkpoints (kinds, integrity, the
newest readable one) is :mod:`tacbpm.checkpoints`.
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import torch

TMP_SUFFIX = ".tmp"
"""Suffix of a checkpoint being written (renamed into place when complete)."""


class WriteError(OSError):
    """A file of a run could not be written (disk full, permissions, ...); the message names the path and cause."""


class CheckpointWriteError(WriteError):
    """A checkpoint could not be written; the message names the path and cause."""


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # some file systems do not open folders
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_tmp(path: Path, write: Callable[[BinaryIO], None], error: type[WriteError]) -> Path:
    """``write`` into ``<path>.tmp``, flushed and fsync'ed; returns it (not yet in place).

    Raises:
        WriteError: Of type ``error``, naming ``path``, if it cannot be written; the temporary file is removed
            whatever stops the write, a signal's exception included.
    """
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    except (OSError, RuntimeError) as err:  # torch's zip writer reports a short write as a RuntimeError
        tmp.unlink(missing_ok=True)
        raise error(f"could not write {path}: {write_failure(err, path.parent)}") from err
    except BaseException:  # a second Ctrl-C or SIGTERM in the middle of the write
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _atomic(path: Path, write: Callable[[BinaryIO], None], error: type[WriteError]) -> Path:
    """``write`` into ``<path>.tmp``, flush and fsync, rename into place, fsync the folder.

    The temporary file is removed whatever stops the write, a signal's exception included.
    """
    tmp = _write_tmp(path, write, error)
    try:
        os.replace(tmp, path)
    except BaseException as err:  # a failed rename, or a signal's exception: no .tmp is left behind
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise error(f"could not write {path}: {write_failure(err, path.parent)}") from err
        raise
    _fsync_dir(path.parent)
    return path


def atomic_save(payload: dict, path: str | Path) -> Path:
    """``torch.save`` to ``<path>.tmp``, flush and fsync, rename into place, fsync the folder.

    A crash at any point leaves the previous file (if any) intact and at most a ``.tmp`` beside it, which
    :func:`remove_stale_tmp` deletes at the next start.

    Raises:
        CheckpointWriteError: If the file cannot be written ("disk full at <folder>" when that is why); the
            temporary file is removed.
    """
    return _atomic(Path(path), lambda f: torch.save(payload, f), CheckpointWriteError)


def atomic_save_set(payloads: dict[Path, dict]) -> list[Path]:
    """``torch.save`` several files as one set: every one to its ``.tmp`` first, then all renamed into place.

    A process killed while the files are written (the slow part) leaves the previous set whole; only the renames,
    microseconds apart, could be cut between (readers of a set check that its members agree, e.g. one iteration).

    Raises:
        CheckpointWriteError: If a file cannot be written; the set's temporary files are removed.
    """
    tmps: dict[Path, Path] = {}
    try:
        for path, payload in payloads.items():
            tmps[Path(path)] = _write_tmp(Path(path), lambda f, p=payload: torch.save(p, f), CheckpointWriteError)
        for path, tmp in tmps.items():
            os.replace(tmp, path)
    except BaseException:  # a failed write, or a signal's exception: no member of the new set is left behind
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)
        raise
    for folder in {path.parent for path in tmps}:
        _fsync_dir(folder)
    return list(tmps)


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write a whole file (config segment, table, calibration) the way :func:`atomic_save` writes checkpoints.

    Readers see the old file or the new one, never a part: a full disk leaves no empty ``config.1.yaml``.

    Raises:
        WriteError: If the file cannot be written ("disk full at <folder>" when that is why).
    """
    blob = data.encode() if isinstance(data, str) else data
    return _atomic(Path(path), lambda f: f.write(blob), WriteError)


@contextmanager
def named_write_errors(path: str | Path, what: str) -> Iterator[None]:
    """OS errors inside the block -> :class:`WriteError` naming ``what`` at ``path`` and why (a full disk).

    For files written as a stream (the MCAP log, a rollout recording, a video), which cannot be swapped in
    whole: a crash keeps what was flushed, and a full disk is named like a checkpoint's.
    """
    try:
        yield
    except WriteError:
        raise
    except OSError as err:
        raise WriteError(f"could not write {what} {path}: {write_failure(err, Path(path).parent)}") from err


def write_failure(err: BaseException, folder: Path) -> str:
    """Why a write failed, in words: a full disk is named as such (also behind torch's zip-writer error)."""
    if isinstance(err, OSError) and err.errno == errno.ENOSPC:
        return f"disk full at {folder}"
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        free = None
    if free is not None and free < 64 * 2**20:
        return f"disk full at {folder} ({free / 2**20:.1f} MiB free)"
    return str(err) or type(err).__name__


def describe_os_error(err: OSError) -> str:
    """One line for an OS error: the file, and a full disk named as such (``could not write x: disk full at d``)."""
    if isinstance(err, WriteError):
        return str(err)
    name = err.filename
    if err.errno == errno.ENOSPC and not name:
        return "disk full; free space"
    if err.errno == errno.ENOSPC:
        return f"could not write {name}: {write_failure(err, Path(name).parent)}; free space and --resume"
    if name and err.strerror:
        return f"{err.strerror}: {name}" + (f" -> {err.filename2}" if err.filename2 else "")
    return str(err) or type(err).__name__


def yaml_problem(err: Exception) -> str:
    """Where and what of a ``yaml.YAMLError``, in one line: ``line 3, column 7: mapping values are not allowed``."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" if mark is not None else problem


class RunBusyError(ValueError):
    """A run folder another process is writing (a second ``--resume`` of a run that is still training)."""


LOCK_INFO = ".lock"
"""File in a locked run folder naming its holder (process, host, start); removed when the lock is released."""


class RunLock:
    """An exclusive lock on a run folder for a run's lifetime: one writer per run.

    ``flock`` on the folder itself, so the kernel releases it when the holder ends however it ends (a crash,
    SIGKILL); :data:`LOCK_INFO` beside it names the holder for the refusal. Linux and macOS; on a file
    system without ``flock`` (some network mounts) the lock is skipped with a note.
    """

    def __init__(self, run_dir: str | Path) -> None:
        import datetime
        import fcntl
        import socket

        self.run_dir = Path(run_dir)
        self._fd: int | None = os.open(self.run_dir, os.O_RDONLY)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            self._fd = None
            try:
                holder = (self.run_dir / LOCK_INFO).read_text().strip()
            except OSError:
                holder = ""
            raise RunBusyError(
                f"{self.run_dir} is in use by another run ({holder or 'its holder did not say who'}); one run "
                "folder has one writer: wait for that run to end, or stop it first"
            ) from None
        except OSError as err:  # no flock here: keep going, unguarded
            print(f"note: cannot lock {self.run_dir} ({err.strerror}); two writers would not be refused")
        stamp = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
        self._info = self.run_dir / LOCK_INFO
        self._info.write_text(f"pid {os.getpid()} on {socket.gethostname()}, since {stamp}\n")

    def release(self) -> None:
        """Give the folder up (idempotent): the holder file goes, then the lock."""
        if self._fd is None:
            return
        self._info.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None


def remove_stale_tmp(folder: str | Path) -> list[Path]:
    """Delete ``*.tmp`` files a killed save left in ``folder``; returns them."""
    stale = sorted(Path(folder).glob(f"*{TMP_SUFFIX}"))
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex): the identity of a prior, a pretrained actor or a zoo entry."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
