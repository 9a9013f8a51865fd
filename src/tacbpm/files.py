"""Checkpoint files that survive crashes and full disks, and reads that name the problem.

The bottom layer of the package (no other ``tacbpm`` imports): models, runners and the CLIs all save and
load through these functions.
"""

from __future__ import annotations

import errno
import hashlib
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
        raise error(f"could not write {path}: {write_failure(err, path.parent)}") from err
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


def _archive_problem(path: Path) -> str | None:
    """Why ``path`` is not an intact ``torch.save`` archive (a member failing its CRC: bit rot), or ``None``."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except zipfile.BadZipFile as err:
        return f"not a complete archive (truncated or not a checkpoint?): {err}"
    except (OSError, RuntimeError, ValueError, EOFError) as err:  # an unreadable or damaged member header
        return f"damaged archive: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
    if bad is not None:
        return f"member {bad} fails its CRC check (bit rot or a damaged copy)"
    return None


def non_finite_tensors(payload: object, prefix: str = "") -> list[str]:
    """Dotted keys of the floating-point tensors in ``payload`` (nested dicts/lists) holding NaN or inf."""
    found = []
    if isinstance(payload, torch.Tensor):
        if payload.is_floating_point() and not bool(torch.isfinite(payload).all()):
            found.append(f"{prefix} ({int((~torch.isfinite(payload)).sum())} of {payload.numel()} values)")
    elif isinstance(payload, dict):
        for key, value in payload.items():
            found += non_finite_tensors(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(payload, (list, tuple)):
        for k, value in enumerate(payload):
            found += non_finite_tensors(value, f"{prefix}[{k}]")
    return found


BUNDLE_FORMAT = "tacbpm.prior_bundle/1"
"""``format`` of a prior bundle (``prior.pt``, :meth:`tacbpm.models.latent_controller.LatentController.save_bundle`)."""

CHECKPOINT_KEYS = {
    "ppo": ("iter", "config", "signature", "obs_groups", "actor_cfg", "actor_state_dict"),
    "multi_teacher": ("iter", "config", "signature", "teachers", "batched"),
    "distillation": ("iter", "config", "signature"),
    "prior_bundle": ("state_dict", "latent_cfg", "dims", "meta"),
}
"""What each kind of tacbpm checkpoint holds at least: a PPO policy (a teacher, a downstream policy, a zoo
entry), eight batched teachers, a distillation run's state, a prior bundle."""


def checkpoint_kind(payload: dict, path: str | Path = "checkpoint") -> str:
    """The kind of a loaded checkpoint (a key of :data:`CHECKPOINT_KEYS`), its header checked.

    Raises:
        ValueError: If ``payload`` is no tacbpm checkpoint, or one that lacks what its kind holds.
    """
    kind = "prior_bundle" if payload.get("format") == BUNDLE_FORMAT else payload.get("kind")
    if kind not in CHECKPOINT_KEYS:
        keys = ", ".join(sorted(map(str, payload))[:6]) or "none"
        raise ValueError(
            f"{path} is not a tacbpm checkpoint (no known kind; its keys: {keys}); give a run's model_<it>.pt, "
            "a teacher_<object>.pt or a prior.pt"
        )
    missing = [key for key in CHECKPOINT_KEYS[kind] if key not in payload]
    if missing:
        raise ValueError(f"{path} is an incomplete tacbpm {kind} checkpoint: it has no {', '.join(missing)}")
    return kind


def read_checkpoint(path: str | Path, map_location: str = "cpu", *, kinds: tuple[str, ...] | None = None) -> dict:
    """Load a tacbpm checkpoint or bundle, checked: intact archive, a dict, finite tensors.

    The archive's CRCs are checked before it is unpickled (``torch.load`` itself reads a flipped byte of a
    weight as a different weight), and every floating-point tensor must be finite (a diverged run's
    checkpoint is refused rather than evaluated, exported or resumed from). So a run folder's fallback to its
    previous checkpoint (:func:`tacbpm.runners.checkpoint.newest_readable_checkpoint`) covers bit rot and
    divergence as it covers a save cut short.

    Raises:
        FileNotFoundError: If there is no such file.
        ValueError: If the file is truncated, corrupt, not a checkpoint (a dict) or holds non-finite values; with
            ``kinds``, also if it is not a complete checkpoint of one of those kinds (:func:`checkpoint_kind`).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    problem = _archive_problem(path)
    if problem is not None:
        raise ValueError(f"{path} is not a readable checkpoint: {problem}")
    try:
        payload = torch.load(path, weights_only=False, map_location=map_location)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, OSError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{path} is not a readable checkpoint (truncated or corrupt?): {reason}") from None
    if not isinstance(payload, dict):
        raise ValueError(f"{path} is not a tacbpm checkpoint (it holds a {type(payload).__name__})")
    if kinds is not None:
        kind = checkpoint_kind(payload, path)
        if kind not in kinds:
            raise ValueError(f"{path} is a tacbpm {kind} checkpoint; this needs a {' or '.join(kinds)} checkpoint")
    bad = non_finite_tensors(payload)
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise ValueError(f"{path} holds non-finite values in {bad[0]}{more} (a diverged run?)")
    return payload
