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
import sys
from pathlib import Path
from typing import Any, TypeVar

import dacite
import yaml

T = TypeVar("T")
_DACITE = dacite.Config(strict=True, cast=[tuple])


def make_run_dir(log_root: str, task: str, name: str) -> Path:
    """``<log_root>/<task>/<timestamp>_<name>/`` (created)."""
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    run_dir = Path(log_root) / task / (f"{stamp}_{name}" if name else stamp)
    k = 1
    while run_dir.exists():  # two runs started within the same second
        run_dir = run_dir.with_name(f"{run_dir.name}-{k}")
        k += 1
    run_dir.mkdir(parents=True)
    return run_dir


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


def load_yaml(path: str | Path) -> dict:
    """A YAML mapping from a file.

    Raises:
        FileNotFoundError: If the file is missing.
        ValueError: If it does not hold a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    return data


def dump_yaml(path: str | Path, data: dict) -> None:
    """Write plain data as YAML."""
    Path(path).write_text(yaml.safe_dump(to_plain(data), sort_keys=False))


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


def command_line() -> str:
    """The command that started this process (stored in the run config)."""
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])


def resolve_resume(path: str) -> tuple[Path, Path]:
    """(run folder, checkpoint) of ``--resume`` given a run folder (latest checkpoint) or a checkpoint file.

    Raises:
        FileNotFoundError: If there is no such folder/file or the folder holds no checkpoint.
    """
    from tacbpm.runners.checkpoint import latest_checkpoint

    p = Path(path)
    if p.is_file():
        return p.parent, p
    if not p.is_dir():
        raise FileNotFoundError(f"--resume: no run folder or checkpoint at {p}")
    return p, latest_checkpoint(p)


USER_ERRORS = (ValueError, KeyError, FileNotFoundError)
"""What bad input raises (unknown names, invalid values, missing files): the CLIs print it and exit 2."""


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
