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
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import dacite
import yaml

T = TypeVar("T")
_DACITE = dacite.Config(strict=True, cast=[tuple])


def plan_run_dir(log_root: str, task: str, name: str) -> Path:
    """``<log_root>/<task>/<timestamp>_<name>/``, not yet created (a run that never starts leaves no folder).

    Raises:
        PermissionError: If the log root cannot be written.
        NotADirectoryError: If a file stands where the log root should be.
    """
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    run_dir = Path(log_root) / task / (f"{stamp}_{name}" if name else stamp)
    k = 1
    while run_dir.exists():  # two runs started within the same second
        run_dir = run_dir.with_name(f"{run_dir.name}-{k}")
        k += 1
    existing = next(p for p in (run_dir, *run_dir.parents) if p.exists())
    if not existing.is_dir():
        raise NotADirectoryError(f"--log-root {log_root}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(f"--log-root {log_root}: {existing} is not writable (choose another --log-root)")
    return run_dir


def make_run_dir(log_root: str, task: str, name: str) -> Path:
    """``<log_root>/<task>/<timestamp>_<name>/`` (created)."""
    run_dir = plan_run_dir(log_root, task, name)
    run_dir.mkdir(parents=True)
    return run_dir


def config_path(run_dir: Path, *, new: bool) -> Path:
    """The newest ``config[.<k>].yaml`` of a run folder, or (``new``) the next free one.

    The first start writes ``config.yaml``; every resume adds ``config.<k>.yaml`` (with its own command
    line) and never rewrites an earlier one.
    """
    k, path = 0, run_dir / "config.yaml"
    while (run_dir / f"config.{k + 1}.yaml").exists():
        k += 1
        path = run_dir / f"config.{k}.yaml"
    if not new:
        return path
    return run_dir / ("config.yaml" if not (run_dir / "config.yaml").exists() else f"config.{k + 1}.yaml")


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
    data = parse_yaml(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    return data


def dump_yaml(path: str | Path, data: dict) -> None:
    """Write plain data as YAML."""
    Path(path).write_text(to_yaml(to_plain(data), sort_keys=False))


def preset_path(name: str) -> Path:
    """A preset by file path or by name in the repository's ``cfg/`` folder."""
    path = Path(name)
    if path.is_file():
        return path
    root = Path(__file__).resolve().parents[3] / "cfg"
    candidate = root / (name if name.endswith(".yaml") else f"{name}.yaml")
    if candidate.is_file():
        return candidate
    known = sorted(p.stem for p in root.glob("*.yaml")) if root.is_dir() else []
    raise FileNotFoundError(f"preset '{name}' not found (file path, or one of: {', '.join(known)})")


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
    from tacbpm.files import read_checkpoint
    from tacbpm.runners.checkpoint import newest_readable_checkpoint

    p = Path(path)
    if p.is_file():
        read_checkpoint(p)
        return p.parent, p
    if not p.is_dir():
        raise FileNotFoundError(f"--resume: no run folder or checkpoint at {p}")
    checkpoint, _, skipped = newest_readable_checkpoint(p)
    if not quiet:
        for why in skipped:
            print(f"--resume: skipping {why}; using {checkpoint.name}", file=sys.stderr)
    return p, checkpoint


USER_ERRORS = (ValueError, KeyError, OSError)
"""What bad input and a hostile machine raise (unknown names, invalid values, missing or corrupt files,
permissions, a full disk): the CLIs print it in one line and exit 2."""


def run_cli(prog: str, prepare: Callable[[], Callable[[], object]]) -> int:
    """Run a CLI in two phases behind one error boundary; returns the exit code.

    ``prepare()`` parses, validates and builds everything (any user error: one line, exit 2, nothing
    written) and returns ``start``, the long part, in which only file-system errors (a full disk,
    permissions) are reported as one line; anything else there is a bug and keeps its traceback.
    """
    from tacbpm.files import CheckpointWriteError

    try:
        start = prepare()
    except USER_ERRORS as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    try:
        start()
    except (CheckpointWriteError, PermissionError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    return 0


def apply_shortcuts(env: object, *, num_envs: int | None, device: str | None, seed: int | None) -> None:
    """Apply the top-level ``--num-envs``/``--device``/``--seed`` flags to an environment config."""
    if num_envs is not None:
        env.scene.num_envs = num_envs
    if device is not None:
        env.scene.device = device
    if seed is not None:
        env.scene.seed = seed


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
