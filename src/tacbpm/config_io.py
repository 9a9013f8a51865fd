"""Config I/O, the library's own: one YAML dialect, dataclass <-> dict, presets (run folders: :mod:`tacbpm.runs`).

- YAML: :func:`parse_yaml` / :func:`load_yaml` read ``1e-6`` as the number it is (PyYAML's YAML 1.1 reads a
  string) and name the file, line and problem of malformed YAML; :func:`to_yaml` / :func:`dump_yaml` write what
  reads back the same (atomically).
- Configs: :func:`to_plain` (dataclasses -> dicts), :func:`from_plain` (strict: unknown keys and wrong types
  named), :func:`env_cfg_from_dict` (a saved environment config of any version), :func:`apply_overrides`.
- Presets shipped in the package (:data:`PRESETS`): :func:`preset_path`, :func:`read_preset` (``base:`` chains).

The CLIs (:mod:`tacbpm.cli`) and the tools use these; nothing here parses a command line.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from pathlib import Path
from typing import Any, TypeVar

import dacite
import yaml

T = TypeVar("T")
_DACITE = dacite.Config(strict=True, cast=[tuple])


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
