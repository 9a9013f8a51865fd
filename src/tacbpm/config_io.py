"""Config I/O and run folders, the library's own: one YAML dialect, dataclass <-> dict, presets, run folders.

- YAML: :func:`parse_yaml` / :func:`load_yaml` read ``1e-6`` as the number it is (PyYAML's YAML 1.1 reads a
  string) and name the file, line and problem of malformed YAML; :func:`to_yaml` / :func:`dump_yaml` write what
  reads back the same (atomically).
- Configs: :func:`to_plain` (dataclasses -> dicts), :func:`from_plain` (strict: unknown keys and wrong types
  named), :func:`env_cfg_from_dict` (a saved environment config of any version), :func:`apply_overrides`.
- Presets shipped in the package (:data:`PRESETS`): :func:`preset_path`, :func:`read_preset` (``base:`` chains).
- Run folders ``<log_root>/<task>/<stamp>_<name>/``: :func:`claim_run_dir`, :func:`config_path` (its config
  segments), :func:`resolve_resume` / :func:`saved_run` (what ``--resume`` continues), :func:`discard_unstarted`.

The CLIs (:mod:`tacbpm.cli`) and the tools use these; nothing here parses a command line.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import os
import re
import shutil
import sys
from pathlib import Path
from typing import Any, TypeVar

import dacite
import yaml

T = TypeVar("T")
_DACITE = dacite.Config(strict=True, cast=[tuple])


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
    if any(p.glob("model_*.pt")):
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


PRESETS = Path(__file__).resolve().parent / "presets"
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
