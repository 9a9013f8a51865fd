"""Checkpoint files that survive crashes and full disks, and reads that name the problem.

The bottom layer of the package (no other ``tacbpm`` imports): models, runners and the CLIs all save and
load through these functions.
"""

from __future__ import annotations

import errno
import os
import pickle
import shutil
import zipfile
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


def _atomic(path: Path, write: Callable[[BinaryIO], None], error: type[WriteError]) -> Path:
    """``write`` into ``<path>.tmp``, flush and fsync, rename into place, fsync the folder.

    The temporary file is removed whatever stops the write, a signal's exception included.
    """
    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except (OSError, RuntimeError) as err:  # torch's zip writer reports a short write as a RuntimeError
        tmp.unlink(missing_ok=True)
        raise error(f"could not write {path}: {_write_failure(err, path.parent)}") from err
    except BaseException:  # a second Ctrl-C or SIGTERM in the middle of the write
        tmp.unlink(missing_ok=True)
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
        raise WriteError(f"could not write {what} {path}: {_write_failure(err, Path(path).parent)}") from err


def _write_failure(err: BaseException, folder: Path) -> str:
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
        return f"could not write {name}: {_write_failure(err, Path(name).parent)}; free space and --resume"
    if name and err.strerror:
        return f"{err.strerror}: {name}" + (f" -> {err.filename2}" if err.filename2 else "")
    return str(err) or type(err).__name__


def yaml_problem(err: Exception) -> str:
    """Where and what of a ``yaml.YAMLError``, in one line: ``line 3, column 7: mapping values are not allowed``."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" if mark is not None else problem


def remove_stale_tmp(folder: str | Path) -> list[Path]:
    """Delete ``*.tmp`` files a killed save left in ``folder``; returns them."""
    stale = sorted(Path(folder).glob(f"*{TMP_SUFFIX}"))
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def read_checkpoint(path: str | Path, map_location: str = "cpu") -> dict:
    """Load a tacbpm checkpoint or bundle, with an error that names the file when it cannot be read.

    Raises:
        FileNotFoundError: If there is no such file.
        ValueError: If the file is truncated, corrupt or not a checkpoint (a dict).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        payload = torch.load(path, weights_only=False, map_location=map_location)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, OSError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{path} is not a readable checkpoint (truncated or corrupt?): {reason}") from None
    if not isinstance(payload, dict):
        raise ValueError(f"{path} is not a tacbpm checkpoint (it holds a {type(payload).__name__})")
    return payload
